//! `cargo run -p sfm --example sift_one -- IMAGE.png [OTHER.png]`: SIFT on one image (and
//! matching against a second), with timing.
use sfm::features::sift::{SiftOptions, extract};

fn load(path: &str) -> sfm::image::GrayImage {
    sfm::image::GrayImage::from_rgb8(&image::open(path).expect("readable image").to_rgb8())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let o = SiftOptions::default();
    let t = std::time::Instant::now();
    let a = extract(&load(&args[0]), &o);
    println!(
        "{} features in {:.1} ms",
        a.len(),
        t.elapsed().as_secs_f64() * 1e3
    );
    if let Some(other) = args.get(1) {
        let b = extract(&load(other), &o);
        let t = std::time::Instant::now();
        let m = sfm::matching::match_features(&a, &b, &Default::default());
        println!(
            "{} x {} features: {} matches in {:.1} ms",
            a.len(),
            b.len(),
            m.len(),
            t.elapsed().as_secs_f64() * 1e3
        );
    }
}
