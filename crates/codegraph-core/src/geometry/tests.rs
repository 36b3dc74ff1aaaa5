use super::*;

/// A camera 1 m above the origin looking straight down, image x along world x.
pub(crate) fn down_camera(width: u32, height: u32, f: f64) -> CameraModel {
    CameraModel {
        intrinsics: CameraIntrinsics {
            width,
            height,
            fx: f,
            fy: f,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
        },
        // camera x = world x, camera y = world -y, camera z = world -z.
        world_from_camera: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, -1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
    }
}

#[test]
fn unproject_then_project_round_trips() {
    let cam = down_camera(64, 48, 50.0);
    cam.validate().unwrap_or_else(|e| panic!("{e}"));
    let p = cam.unproject(10.5, 7.5, 0.8);
    assert!((p[2] - 0.2).abs() < 1e-9, "{p:?}");
    let (u, v) = cam.project(p).unwrap_or_else(|| panic!("behind"));
    assert!((u - 10.5).abs() < 1e-9 && (v - 7.5).abs() < 1e-9);
    assert_eq!(cam.project([0.0, 0.0, 2.0]), None, "behind the camera");
}

#[test]
fn top_down_is_declared_or_inferred_from_the_pose() {
    let cam = down_camera(64, 48, 50.0);
    let mut g = ViewGeometry {
        camera: Some(cam),
        ..ViewGeometry::default()
    };
    assert_eq!(g.is_top_down(0.866), Some(true));
    g.top_down = Some(false);
    assert_eq!(g.is_top_down(0.866), Some(false), "a declaration wins");
    assert_eq!(ViewGeometry::default().is_top_down(0.866), None);
    // Tilted 45 degrees from straight down: not top-down at 30 degrees.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let mut tilted = cam;
    tilted.world_from_camera = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, -s, s, 0.0],
        [0.0, -s, -s, 1.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    tilted.validate().unwrap_or_else(|e| panic!("{e}"));
    let g = ViewGeometry {
        camera: Some(tilted),
        ..ViewGeometry::default()
    };
    assert_eq!(g.is_top_down(0.866), Some(false));
}

#[test]
fn bad_geometry_is_named() {
    let mut cam = down_camera(64, 48, 50.0);
    cam.world_from_camera[0][0] = 2.0;
    let e = cam
        .validate()
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("orthonormal"), "{e}");
    let mut cam = down_camera(64, 48, 50.0);
    cam.intrinsics.fx = f64::NAN;
    assert!(cam.validate().is_err());
    let depth =
        DepthMap::from_millimetres(64, 48, &vec![800; 64 * 48]).unwrap_or_else(|e| panic!("{e}"));
    let no_camera = ViewGeometry {
        depth: Some(Arc::new(depth.clone())),
        ..ViewGeometry::default()
    };
    let e = no_camera
        .validate(None)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("without the view's camera"), "{e}");
    let wrong_size = ViewGeometry {
        camera: Some(down_camera(32, 24, 25.0)),
        depth: Some(Arc::new(depth)),
        ..ViewGeometry::default()
    };
    assert!(wrong_size.validate(None).is_err());
    assert!(DepthMap::from_metres(4, 4, vec![1.0; 15]).is_err());
}

#[test]
fn depth_units_and_missing_readings() {
    let d = DepthMap::from_millimetres(2, 1, &[0, 1500]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(d.metres_at(0, 0), None, "0 mm is no reading");
    assert!(d.metres_at(1, 0).is_some_and(|m| (m - 1.5).abs() < 1e-6));
    assert_eq!(d.metres_at(2, 0), None);
    let d = DepthMap::from_metres(2, 1, vec![f32::NAN, -1.0]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((d.metres_at(0, 0), d.metres_at(1, 0)), (None, None));
}

#[test]
fn mask_points_land_in_the_world_and_are_bounded() {
    let cam = down_camera(640, 480, 500.0);
    let depth =
        DepthMap::from_metres(640, 480, vec![0.9; 640 * 480]).unwrap_or_else(|e| panic!("{e}"));
    let mut mask = Mask::new(640, 480).unwrap_or_else(|e| panic!("{e}"));
    mask.fill_box(crate::PixelBox::new(0, 0, 640, 480));
    let points = world_points(&mask, &cam, &depth).unwrap_or_else(|e| panic!("{e}"));
    assert!(points.len() <= MAX_POINTS_PER_MASK && points.len() > MAX_POINTS_PER_MASK / 2);
    assert!(
        points.iter().all(|p| (p[2] - 0.1).abs() < 1e-5),
        "a plane 0.1 m above the floor"
    );
}
