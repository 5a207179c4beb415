//! `cargo run -p sfm --example pipeline -- DATASET OUT [orb]`: the pipeline with default
//! settings (or ORB features), printing run.json's headline.
fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let mut s = sfm::pipeline::Settings::default();
    if a.get(2).is_some_and(|x| x == "orb") {
        s.features = sfm::pipeline::FeatureKind::Orb;
        s.matching.max_distance = 64.0;
    }
    let r =
        sfm::pipeline::run(std::path::Path::new(&a[0]), std::path::Path::new(&a[1]), &s).summary;
    println!(
        "{} {}/{} points {} {:.1} s {:?}",
        r.status, r.registered, r.images, r.points, r.seconds.total, r.error
    );
}
