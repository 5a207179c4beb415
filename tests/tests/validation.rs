//! `bench validate` at a small size: the exact checks must hold exactly, the projection must be
//! unbiased to 0.02 px, and the experiments must be able to fail (bilinear sampling smooths,
//! Mitchell spreads).

use bench::validate::{ValidateOptions, run};

#[test]
fn validation_experiments_hold_at_small_size() {
    let options = ValidateOptions {
        pixel_scale: 0.0625,
        images_per_camera: 8,
        min_corners_per_camera: 100,
        max_images_per_camera: 240,
        samples_per_pixel: 16,
        control_images: 100,
        seed: 7,
        figures_dir: None,
    };
    let report = run(&options, &mut |_| {});
    assert!(report.roundtrip_points > 1000);
    assert!(
        report.roundtrip_max_px <= 1e-6,
        "round trip {} px",
        report.roundtrip_max_px
    );
    assert_eq!(report.roundtrip_models.len(), 6);
    assert_eq!(report.psf.no_aa_center_fraction, 1.0);
    assert_eq!(report.psf.box_aa_center_fraction, 1.0);
    assert!(
        report.psf.mitchell_aa_center_fraction < 0.95,
        "Mitchell must spread: {}",
        report.psf.mitchell_aa_center_fraction
    );
    assert!(report.psf.gaussian_aa_center_fraction < 0.95);
    assert!(report.texture.compared_pixels > 100_000);
    assert_eq!(report.texture.nearest_mismatched_pixels, 0);
    assert!(report.texture.bilinear_mismatched_pixels > report.texture.compared_pixels / 2);
    assert_eq!(report.projection.len(), 5);
    for cam in &report.projection {
        assert!(
            cam.corners >= 100,
            "hFOV {}: only {} corners",
            cam.hfov_deg,
            cam.corners
        );
        assert!(
            cam.mean_dx_px.abs() <= 0.02 && cam.mean_dy_px.abs() <= 0.02,
            "hFOV {}: mean dx {} dy {}",
            cam.hfov_deg,
            cam.mean_dx_px,
            cam.mean_dy_px
        );
        assert!(
            cam.var_dx_px2 < 0.05 && cam.var_dy_px2 < 0.05,
            "hFOV {}: var {} {}",
            cam.hfov_deg,
            cam.var_dx_px2,
            cam.var_dy_px2
        );
    }
    let c = &report.detector_control;
    assert!(c.corners > 1000 && c.mean_dx_px.abs() < 0.01 && c.mean_dy_px.abs() < 0.01);
    // The JSON keys users rely on.
    let json = serde_json::to_value(&report).unwrap();
    for key in [
        "projection",
        "detector_control",
        "roundtrip_max_px",
        "psf",
        "texture",
    ] {
        assert!(json.get(key).is_some(), "missing {key}");
    }
    for key in [
        "hfov_deg",
        "width",
        "height",
        "images",
        "corners",
        "mean_dx_px",
        "mean_dy_px",
        "var_dx_px2",
        "var_dy_px2",
    ] {
        assert!(
            json["projection"][0].get(key).is_some(),
            "missing projection.{key}"
        );
    }
}
