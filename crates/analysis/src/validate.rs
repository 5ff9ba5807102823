//! `katoptra validate`: every study of issue #5 on the prototype rigs, as one data set.

use crate::studies::{
    Case, Settings, StudyError, dual_pinhole, focus, ghosts, images, resolution, single_viewpoint,
};
use crate::unwarp::{PanoramaStudy, UnwarpStudy, figure9, figure12};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The rigs the report studies, all derived from scene files.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Rigs {
    /// The paper's Figure 2 rig (lens centre at the tip) and Figure 3 rig (front focal point
    /// at the tip), as given.
    pub fig2: Case,
    pub fig3: Case,
    /// Figure 3 with the stop moved to the front focal plane: the entrance pupil (the
    /// effective viewpoint) is then at the tip, as the paper intends for F.
    pub fig3_stop_at_f: Case,
    pub paraboloid: Case,
    pub hyperboloid: Case,
    /// The occluders of the housing scene (JSON), applied to the other rigs in the ghost study.
    pub housing_occluders: String,
    /// The dot-grid scenes of the Figure 9 experiment (Figure 3 rig first, then Figure 2).
    pub dots: Vec<Case>,
    /// The stripes scenes of the Figure 12 panoramas (cone, then paraboloid).
    pub stripes: Vec<Case>,
}

impl Rigs {
    /// The bundled rigs: `fig2` and `fig3` are the scenes validated (defaults: the two bundled
    /// prototype scenes); the comparison mirrors and the housing come from `scenes_dir`.
    pub fn new(fig2: &Path, fig3: &Path, scenes_dir: &Path) -> Result<Self, StudyError> {
        let housing_path = scenes_dir.join("lin-bajcsy-2001-fig3-housing.json");
        let housing_text = std::fs::read_to_string(&housing_path).map_err(|e| StudyError {
            case: "housing".into(),
            message: format!("{}: {e}", housing_path.display()),
        })?;
        let housing: serde_json::Value =
            serde_json::from_str(&housing_text).map_err(|e| StudyError {
                case: "housing".into(),
                message: format!("{}: {e}", housing_path.display()),
            })?;
        let fig3_case = Case::new("Figure 3 (F at the tip, stop at the lens)", fig3, &[]);
        Ok(Self {
            fig2: Case::new("Figure 2 (C at the tip)", fig2, &[]),
            fig3_stop_at_f: fig3_case.with(
                "Figure 3 with the stop at F (pupil at the tip)",
                &["camera.stop.position=front_focal_plane".into()],
            ),
            fig3: fig3_case,
            paraboloid: Case::new(
                "paraboloid, orthographic camera",
                &scenes_dir.join("lin-bajcsy-2001-fig11-paraboloid.json"),
                &[],
            ),
            hyperboloid: Case::new(
                "hyperboloid, camera at the far focus",
                &scenes_dir.join("lin-bajcsy-2001-fig11-hyperboloid.json"),
                &[],
            ),
            housing_occluders: housing["occluders"].to_string(),
            dots: vec![
                Case::new(
                    "Figure 3 rig, dot grid",
                    &scenes_dir.join("lin-bajcsy-2001-fig3-dots.json"),
                    &[],
                ),
                Case::new(
                    "Figure 2 rig, dot grid",
                    &scenes_dir.join("lin-bajcsy-2001-fig2-dots.json"),
                    &[],
                ),
            ],
            stripes: vec![
                Case::new(
                    "cone (Figure 3 rig), stripes",
                    &scenes_dir.join("lin-bajcsy-2001-fig3-stripes.json"),
                    &[],
                ),
                Case::new(
                    "paraboloid, orthographic camera, stripes",
                    &scenes_dir.join("lin-bajcsy-2001-fig11-paraboloid.json"),
                    &[],
                ),
            ],
        })
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ValidationResults {
    pub settings: Settings,
    pub rigs: Rigs,
    pub single_viewpoint: single_viewpoint::SingleViewpointStudy,
    pub dual_pinhole: dual_pinhole::DualPinholeStudy,
    pub focus: focus::FocusStudy,
    pub ghosts: ghosts::GhostStudy,
    pub resolution: resolution::ResolutionStudy,
    /// Claim 7 for the Figure 3 rig: the paper's formula with the camera's vertical field of
    /// view, and the chief rays' range along the central column and over the whole sensor.
    pub formula_elevation_range_deg: Option<[f64; 2]>,
    pub traced_elevation_range_deg: Option<[f64; 2]>,
    pub full_sensor_elevation_range_deg: Option<[f64; 2]>,
    /// Ray diagrams like the paper's Figures 1-6.
    pub diagrams: Vec<crate::diagrams::Diagram>,
    /// Rendered omni images (Figures 8 and 11, ghost layers, Figure 2 against Figure 3).
    pub images: images::ImageStudy,
    /// The Figure 9 experiment per dot-grid rig (claim 5).
    pub unwarp: Vec<UnwarpStudy>,
    /// The Figure 12 panoramas.
    pub panoramas: PanoramaStudy,
}

pub fn run(rigs: &Rigs, settings: &Settings) -> Result<ValidationResults, StudyError> {
    let single_viewpoint =
        single_viewpoint::run(&rigs.fig2, &rigs.fig3, &rigs.fig3_stop_at_f, settings)?;
    let dual = dual_pinhole::run(&rigs.fig3, &rigs.fig2, &rigs.fig3, settings)?;
    let focus_cases = [
        rigs.fig2.clone(),
        rigs.fig3.clone(),
        rigs.paraboloid.clone(),
        rigs.hyperboloid.clone(),
    ];
    let focus = focus::run(&focus_cases, settings)?;
    let ghosts = ghosts::run(&rigs.fig2, &rigs.fig3, &rigs.housing_occluders, settings)?;
    let resolution = resolution::run(&focus_cases, settings)?;
    let fig3 = rigs.fig3.load()?;
    let check = crate::check::check_report(&fig3);
    let diagrams = diagrams(rigs)?;
    let image_cases = [
        rigs.fig2.clone(),
        rigs.fig3.clone(),
        rigs.fig3_stop_at_f.clone(),
        rigs.paraboloid.clone(),
        rigs.hyperboloid.clone(),
    ];
    let images = images::run(&image_cases, settings)?;
    // The dot-grid rigs at once (each experiment's numbers are its own; in rig order).
    let unwarp = rigs
        .dots
        .par_iter()
        .map(|case| figure9(case, settings))
        .collect::<Result<Vec<_>, _>>()?;
    let panoramas = figure12(&rigs.stripes, settings)?;
    let cone = check.cone.as_ref();
    Ok(ValidationResults {
        settings: *settings,
        rigs: rigs.clone(),
        single_viewpoint,
        dual_pinhole: dual,
        focus,
        ghosts,
        resolution,
        formula_elevation_range_deg: cone.and_then(|c| c.elevation_range_formula_deg),
        traced_elevation_range_deg: cone.and_then(|c| c.elevation_range_traced_deg),
        full_sensor_elevation_range_deg: cone
            .and_then(|c| c.elevation_range_traced_full_sensor_deg),
        diagrams,
        images,
        unwarp,
        panoramas,
    })
}

/// The paper's figures redrawn by the simulator: each rig focused on the virtual image of
/// its world point B (30 mm from the tip, so that B, b and the rig fit in one drawing).
fn diagrams(rigs: &Rigs) -> Result<Vec<crate::diagrams::Diagram>, StudyError> {
    use crate::diagrams::{field_of_view, ray_diagram, thin_lens};
    use crate::studies::{cone_virtual_image, focus_on};
    let d = 30.0;
    let focused = |case: &Case, el: f64| -> Result<katoptra_optics::Rig, StudyError> {
        let base = case.load()?;
        let b = katoptra_optics::math::direction_from_az_el(0.0, el.to_radians()) * d;
        let image = cone_virtual_image(&base.rig, &b).unwrap_or(b);
        Ok(case
            .with(case.name.clone(), &[focus_on(&base.rig, &image)])
            .load()?
            .rig)
    };
    let mut out = Vec::new();
    let fig2 = focused(&rigs.fig2, 12.0)?;
    let fig3 = focused(&rigs.fig3, 12.0)?;
    out.extend(ray_diagram(
        &fig2,
        "fig1_geometry",
        "Cone geometry with the pupil at the tip (paper's Figure 1)",
        &[("a", 4.0), ("b", 12.0)],
        d,
        5,
        false,
    ));
    out.extend(ray_diagram(
        &fig2,
        "fig2_rays",
        "Lens centre at the tip (paper's Figure 2)",
        &[("b", 12.0)],
        d,
        9,
        false,
    ));
    out.extend(ray_diagram(
        &fig3,
        "fig3_rays",
        "Front focal point at the tip (paper's Figure 3)",
        &[("b", 12.0)],
        d,
        9,
        false,
    ));
    out.extend(ray_diagram(
        &fig2,
        "fig5_ghost",
        "The opposite-side point BB (paper's Figure 5)",
        &[("b", 12.0)],
        d,
        9,
        true,
    ));
    out.push(thin_lens(&fig3));
    out.extend(field_of_view(&rigs.fig3.load()?.rig));
    Ok(out)
}

/// Where the bundled scenes are, for a scene path given on the command line.
pub fn scenes_dir_of(scene: &Path) -> PathBuf {
    scene
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}
