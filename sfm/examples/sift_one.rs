//! `cargo run -p sfm --example sift_one -- IMAGE.png`: SIFT on one image, with timing.
fn main() {
    let path = std::env::args().nth(1).expect("usage: sift_one IMAGE");
    let img = image::open(&path).expect("readable image").to_rgb8();
    let g = sfm::image::GrayImage::from_rgb8(&img);
    let t = std::time::Instant::now();
    let f = sfm::features::sift::extract(&g, &sfm::features::sift::SiftOptions::default());
    println!("{} features in {:.1} ms", f.len(), t.elapsed().as_secs_f64() * 1e3);
}
