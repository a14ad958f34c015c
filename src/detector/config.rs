//! Every detector setting in one place, with the paper's values as defaults.

use serde::{Deserialize, Serialize};

/// Whether fibers are darker or lighter than the background.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// Fibers are whichever class is the minority after thresholding.
    #[default]
    Auto,
    /// Fibers are darker than the background (transmitted light, the paper's images).
    Dark,
    /// Fibers are lighter than the background.
    Light,
}

impl Polarity {
    /// How far `value` lies from `background` towards the fibers' side: below it for dark
    /// fibers (and for `Auto`, which the detector resolves before it measures contrast), above
    /// it for light ones.
    ///
    /// ```
    /// use fiber_ends::detector::Polarity;
    /// assert_eq!(Polarity::Dark.towards_fibers(150.0, 200.0), 50.0);
    /// assert_eq!(Polarity::Light.towards_fibers(150.0, 200.0), -50.0);
    /// ```
    pub fn towards_fibers<T: std::ops::Sub<Output = T>>(self, value: T, background: T) -> T {
        match self {
            Polarity::Light => value - background,
            _ => background - value,
        }
    }
}

/// How the two ends of a fiber are chosen among its skeleton endpoints.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's rule: extreme endpoint candidates along the first principal axis. Kept for
    /// comparison and for the paper's own figures.
    Paper,
    /// The default, beyond the paper (issue 6): the two ends of the longest geodesic path of
    /// the spur-pruned skeleton graph, extended to the mask edge, with entanglement flags, grasp
    /// points and measurements. Settings in [`GraphParams`]. It measures better than `Paper` on
    /// every synthetic scenario (README, "Accuracy").
    #[default]
    Graph,
}

/// Settings of the skeleton-graph method. Lengths are in pixels; where a length must scale with
/// the fiber, it is a multiple of the local fiber width measured by the distance transform.
///
/// ```
/// use fiber_ends::detector::DetectorConfig;
/// let cfg: DetectorConfig =
///     serde_json::from_str(r#"{"method": "graph", "graph": {"grasp_offset_px": 35}}"#).unwrap();
/// assert_eq!(cfg.graph.grasp_offset_px, 35.0);
/// assert_eq!(cfg.graph.spur_factor, 1.5);
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraphParams {
    /// An end branch shorter than this many local fiber widths (at its junction) is a fibril
    /// tail or thinning artefact and is pruned. Default `1.5`: a blunt tip's fork (about half a
    /// width) and bumps of the edge up to a width high go, a crossing fiber's arm stays.
    pub spur_factor: f64,
    /// At a junction where a fiber body meets only end branches shorter than this many widths,
    /// the straightest one is the fiber's end and the others are fibril tails, pruned whatever
    /// their length. Default `4`.
    pub tip_fork_max_widths: f64,
    /// Before tip extension, this many widths of centreline are taken off each end: there
    /// thinning bends towards a corner of the tip. Default `0.5`.
    pub tip_trim_widths: f64,
    /// The end tangent for tip extension is fitted over this many widths of centreline
    /// (at least 3 px). Default `1.5`.
    pub tangent_fit_widths: f64,
    /// A tip is extended to the mask's edge by at most this many widths plus 2 px, and from
    /// there into a faint tip by at most this many widths again. Default `1.5`.
    pub max_tip_extension_widths: f64,
    /// A branch counts as a strand of a fiber for entanglement when it is at least this many
    /// widths long (shorter ones are tails). Default `2.5`.
    pub strand_min_widths: f64,
    /// An end branch whose mean width is under this fraction of the component's median width is
    /// a fibril, not a fiber, when shorter than `fibril_max_widths` widths and than the shortest
    /// fiber (`min_fiber_length_um` at the scale, else `min_fiber_length_px`): it is pruned, and
    /// does not count as a strand of an entanglement. Default `0.6`.
    pub fibril_width_ratio: f64,
    /// Fibril end branches (see `fibril_width_ratio`) shorter than this many fiber widths (and
    /// than the shortest fiber) are pruned; longer thin branches are kept as thin fibers.
    /// Default `8` (fibril bundles out of a tip reach a few widths).
    pub fibril_max_widths: f64,
    /// Junctions joined by a branch shorter than this many junction widths are one crossing
    /// (thinning splits an X into two junctions a bridge apart). Default `2.0`.
    pub junction_merge_widths: f64,
    /// A component whose area exceeds this multiple of (median width × (centreline length +
    /// median width)) holds more than one fiber can cover. Default `2.0`.
    pub max_area_ratio: f64,
    /// Through a junction, two branches are the same fiber when the direction turns by at most
    /// this many degrees. Default `35`.
    pub crossing_max_turn_deg: f64,
    /// Half-length of the chords compared to find kinks, px. Default `6`.
    pub kink_window_px: f64,
    /// A change of direction sharper than this between the chords before and after a point is
    /// a kink, degrees. Default `45`.
    pub kink_angle_deg: f64,
    /// Spacing of the width profile along the centreline, px. Default `5`.
    pub width_profile_step_px: f64,
    /// Distance of each grasp point inward from its end along the centreline, px. Default `20`.
    pub grasp_offset_px: f64,
    /// Radius of the circle around a grasp point that must be free of other objects (the
    /// gripper jaws), px. Default `12`.
    pub clearance_radius_px: f64,
    /// Fibers shorter than this (contour length) are not graspable, px. Default `60`.
    pub min_graspable_length_px: f64,
    /// `grasp_offset_px` in micrometers, used instead of it when the image scale is known
    /// ([`DetectorConfig::meters_per_pixel`]); `0` = use the pixel setting. Default `0`.
    pub grasp_offset_um: f64,
    /// `clearance_radius_px` in micrometers, used instead of it when the scale is known;
    /// `0` = use the pixel setting. Default `0`.
    pub clearance_radius_um: f64,
    /// `min_graspable_length_px` in micrometers, used instead of it when the scale is known;
    /// `0` = use the pixel setting. Default `0`.
    pub min_graspable_length_um: f64,
    /// When the scale is known, objects whose contour length is under this are fines or
    /// debris, not fibers, and are not reported, µm. Default `200` (ISO 16065-2 does not count
    /// particles under 0.2 mm as fibers); `0` keeps them. Without a scale
    /// `min_fiber_length_px` applies.
    pub min_fiber_length_um: f64,
    /// When the scale is known, objects whose mean width is under this are lines, not fibers
    /// (a meniscus edge on a wet sample, a scratch, a loose fibril), and are not reported, µm.
    /// Default `6`: the thinnest fibers are 16 µm thick, and a faint one's mask is narrower than
    /// the fiber, but not by that much. `0` keeps them. Without a scale no width rule applies
    /// (at the lowest zoom a fiber is barely a pixel wide).
    pub min_fiber_width_um: f64,
    /// When the scale is known, stretches of the mask narrower than this (by their mean
    /// distance to the background) and longer than eight times this are lines (the edges of
    /// water films and droplets, scratches) and are cut out before the objects are labelled, so
    /// that a line touching a fiber does not make a tangle of it, µm. Default `7`: the thinnest
    /// fibers are 16 µm thick, but a faint one's mask can be a few pixels narrower (at 12 µm
    /// the synthetic sets lost thin fibers, at 9 µm one), and at the node's default scale of
    /// 1 µm/px the limit is 7 px. A fiber's tapered tip or a twisted ribbon is narrower only
    /// over a short stretch, which is kept. `0` cuts nothing.
    pub line_width_um: f64,
    /// Long stretches of the mask narrower than this that leave a fiber at an angle and run on
    /// to another fiber or to the border are lines too (the wider meniscus lines and droplet
    /// rims), and are cut out with the thin ones, µm. Default `12`: under the 16 µm of the
    /// thinnest fibers, whose masks can be a few pixels narrower. Unlike `line_width_um` it
    /// leaves every stretch with a free end (a thin fiber resting on another, or leaving the
    /// frame alone) and every stretch that goes on in the direction of the thicker mask at both
    /// ends (a fiber narrowing and widening again), so it can be as wide as the thinnest
    /// fibers' masks. `0` cuts nothing.
    pub joining_line_width_um: f64,
    /// Segmentation by hysteresis for faint fibers: pixels this fraction of the way from the
    /// background level to Otsu's level join the Otsu pixels they touch; `0` turns it off
    /// (plain Otsu, as the paper). Default `0`: on the synthetic sets `0.5` lowered recall
    /// (noise joins the fibers and merges them with debris), so it stays an option.
    pub hysteresis_weak_fraction: f64,
    /// An end within this distance of the image edge is a border end (the fiber is cut there),
    /// px. Default `2`.
    pub border_margin_px: f64,
    /// Without a known scale, objects whose centreline is shorter than this are fines or debris,
    /// not fibers, px (with one, `min_fiber_length_um` applies).
    /// The graph method uses this (and [`min_aspect_ratio`](Self::min_aspect_ratio)) instead of
    /// the paper's rule relative to the largest object, which drops every fiber under 0.3x the
    /// longest one although real samples span 0.6-7 mm. Default `40`.
    pub min_fiber_length_px: f64,
    /// Objects whose centreline length is under this multiple of their mean width are blobs
    /// (trash, dust), not fibers. Default `3`.
    pub min_aspect_ratio: f64,
    /// Estimate the background on a coarse grid and flat-field correct the image when the
    /// lighting is measurably uneven (wet droplets), without the user choosing a median window.
    /// An explicit `median_window` replaces it. Default `true`.
    pub auto_background: bool,
    /// Join two objects whose skeleton ends face each other across a gap narrower than the
    /// fiber (a crack or a light spot broke one fiber in two), and two that end at either end of
    /// one specular glint (it outshone the wet fiber under it). Default `true`.
    pub bridge_cracks: bool,
    /// When fibers are dark and the image has light objects too, take the light that specular
    /// glints add off the image before thresholding, so that fibers under a glint's fringe are
    /// found whole. Default `true`.
    pub remove_glare: bool,
    /// Relative range `(max - min) / max` of the background estimate above which the image is
    /// corrected. Default `0.02`: a dry image's vignetting of a few percent already darkens its
    /// corners as much as a faint fiber (absorbance 7-20 %) darkens the background, and Otsu then
    /// takes the corners for fibers; droplets go far over.
    pub uneven_lighting_threshold: f64,
    /// Otsu's level closer to the background level than this many noise deviations means the
    /// fibers are faint, and they are found by hysteresis on the smoothed image (as they are
    /// when nothing Otsu finds is as long as the shortest fiber). Default `6`.
    pub faint_separation_sigmas: f64,
    /// Faint mode: pixels this many deviations of the smoothed noise from the background seed
    /// fibers. Default `5`.
    pub faint_seed_sigmas: f64,
    /// Faint mode: connected pixels this many deviations from the background join the seeds.
    /// Default `4.5`: lower, the smoothed noise around a faint tip joins it and carries the end
    /// past the tip.
    pub faint_grow_sigmas: f64,
}

impl Default for GraphParams {
    fn default() -> Self {
        GraphParams {
            spur_factor: 1.5,
            tip_fork_max_widths: 4.0,
            tip_trim_widths: 0.5,
            tangent_fit_widths: 1.5,
            max_tip_extension_widths: 1.5,
            strand_min_widths: 2.5,
            fibril_width_ratio: 0.6,
            fibril_max_widths: 8.0,
            junction_merge_widths: 2.0,
            max_area_ratio: 2.0,
            crossing_max_turn_deg: 35.0,
            kink_window_px: 6.0,
            kink_angle_deg: 45.0,
            width_profile_step_px: 5.0,
            grasp_offset_px: 20.0,
            clearance_radius_px: 12.0,
            min_graspable_length_px: 60.0,
            grasp_offset_um: 0.0,
            clearance_radius_um: 0.0,
            min_graspable_length_um: 0.0,
            min_fiber_length_um: 200.0,
            min_fiber_width_um: 6.0,
            line_width_um: 7.0,
            joining_line_width_um: 12.0,
            hysteresis_weak_fraction: 0.0,
            border_margin_px: 2.0,
            min_fiber_length_px: 40.0,
            min_aspect_ratio: 3.0,
            auto_background: true,
            bridge_cracks: true,
            remove_glare: true,
            uneven_lighting_threshold: 0.02,
            faint_separation_sigmas: 6.0,
            faint_seed_sigmas: 5.0,
            faint_grow_sigmas: 4.5,
        }
    }
}

/// `um` micrometres in pixels at `meters_per_pixel`, or `without_scale` pixels when the scale is
/// not known.
///
/// ```
/// use fiber_ends::detector::config::micrometres_in_pixels;
/// assert!((micrometres_in_pixels(60.0, Some(2e-6), 16.0) - 30.0).abs() < 1e-9);
/// assert_eq!(micrometres_in_pixels(60.0, None, 16.0), 16.0);
/// ```
pub fn micrometres_in_pixels(um: f64, meters_per_pixel: Option<f64>, without_scale: f64) -> f64 {
    meters_per_pixel.map_or(without_scale, |scale| um * 1e-6 / scale)
}

impl GraphParams {
    /// These settings with the micrometer lengths converted to pixels at `meters_per_pixel`
    /// where they are set (non-zero) and the scale is known; the pixel settings otherwise.
    ///
    /// ```
    /// use fiber_ends::detector::GraphParams;
    /// let p = GraphParams { grasp_offset_um: 50.0, ..GraphParams::default() };
    /// assert!((p.in_pixels(Some(2.5e-6)).grasp_offset_px - 20.0).abs() < 1e-9);
    /// assert_eq!(p.in_pixels(None).grasp_offset_px, p.grasp_offset_px);
    /// // Not set in micrometers: the pixel setting stays.
    /// assert_eq!(p.in_pixels(Some(2.5e-6)).clearance_radius_px, p.clearance_radius_px);
    /// // The shortest fiber, 200 µm by default, is as `shortest_fiber_px` gives it.
    /// assert_eq!(p.in_pixels(Some(2e-6)).min_fiber_length_px, 100.0);
    /// ```
    pub fn in_pixels(&self, meters_per_pixel: Option<f64>) -> GraphParams {
        let mut out = self.clone();
        if let Some(scale) = meters_per_pixel {
            let px = |um: f64, fallback: f64| {
                if um > 0.0 {
                    um * 1e-6 / scale
                } else {
                    fallback
                }
            };
            out.grasp_offset_px = px(self.grasp_offset_um, self.grasp_offset_px);
            out.clearance_radius_px = px(self.clearance_radius_um, self.clearance_radius_px);
            out.min_graspable_length_px =
                px(self.min_graspable_length_um, self.min_graspable_length_px);
            // The shortest fiber also bounds how long a fibril can be (see `fibril_width_ratio`).
            out.min_fiber_length_px = self.shortest_fiber_px(meters_per_pixel);
        }
        out
    }

    /// The shortest contour length of a reported fiber in pixels: `min_fiber_length_um` at
    /// `meters_per_pixel` when the scale is known, else `min_fiber_length_px`.
    ///
    /// ```
    /// use fiber_ends::detector::GraphParams;
    /// let p = GraphParams::default();
    /// assert_eq!(p.shortest_fiber_px(Some(2e-6)), 100.0); // 200 µm at 2 µm/px
    /// assert_eq!(p.shortest_fiber_px(None), p.min_fiber_length_px);
    /// ```
    pub fn shortest_fiber_px(&self, meters_per_pixel: Option<f64>) -> f64 {
        micrometres_in_pixels(
            self.min_fiber_length_um,
            meters_per_pixel,
            self.min_fiber_length_px,
        )
    }

    /// The narrowest mean width of a reported fiber in pixels: `min_fiber_width_um` at
    /// `meters_per_pixel` when the scale is known, else 0 (no width rule).
    ///
    /// ```
    /// use fiber_ends::detector::GraphParams;
    /// let p = GraphParams::default();
    /// assert_eq!(p.narrowest_fiber_px(Some(2e-6)), 3.0); // 6 µm at 2 µm/px
    /// assert_eq!(p.narrowest_fiber_px(None), 0.0);
    /// ```
    pub fn narrowest_fiber_px(&self, meters_per_pixel: Option<f64>) -> f64 {
        micrometres_in_pixels(self.min_fiber_width_um, meters_per_pixel, 0.0)
    }

    /// The width under which a long stretch of the mask is a line, in pixels: `line_width_um`
    /// at `meters_per_pixel` when the scale is known, else 0 (no line is cut).
    ///
    /// ```
    /// use fiber_ends::detector::GraphParams;
    /// let p = GraphParams::default();
    /// assert_eq!(p.line_width_px(Some(2e-6)), 3.5); // 7 µm at 2 µm/px
    /// assert_eq!(p.line_width_px(None), 0.0);
    /// ```
    pub fn line_width_px(&self, meters_per_pixel: Option<f64>) -> f64 {
        micrometres_in_pixels(self.line_width_um, meters_per_pixel, 0.0)
    }

    /// The width under which a long stretch of the mask that joins fibers at an angle is a line,
    /// in pixels: `joining_line_width_um` at `meters_per_pixel` when the scale is known, else 0.
    ///
    /// ```
    /// use fiber_ends::detector::GraphParams;
    /// let p = GraphParams::default();
    /// assert_eq!(p.joining_line_width_px(Some(3e-6)), 4.0); // 12 µm at 3 µm/px
    /// assert_eq!(p.joining_line_width_px(None), 0.0);
    /// ```
    pub fn joining_line_width_px(&self, meters_per_pixel: Option<f64>) -> f64 {
        micrometres_in_pixels(self.joining_line_width_um, meters_per_pixel, 0.0)
    }

    /// Checks ranges: every length and factor must be finite and non-negative, the steps and
    /// windows positive, the angles within (0, 180].
    pub fn validate(&self) -> Result<(), ConfigError> {
        let non_negative = [
            ("graph.spur_factor", self.spur_factor),
            ("graph.tip_fork_max_widths", self.tip_fork_max_widths),
            ("graph.tip_trim_widths", self.tip_trim_widths),
            ("graph.tangent_fit_widths", self.tangent_fit_widths),
            (
                "graph.max_tip_extension_widths",
                self.max_tip_extension_widths,
            ),
            ("graph.strand_min_widths", self.strand_min_widths),
            ("graph.fibril_width_ratio", self.fibril_width_ratio),
            ("graph.fibril_max_widths", self.fibril_max_widths),
            ("graph.junction_merge_widths", self.junction_merge_widths),
            ("graph.grasp_offset_px", self.grasp_offset_px),
            ("graph.clearance_radius_px", self.clearance_radius_px),
            (
                "graph.min_graspable_length_px",
                self.min_graspable_length_px,
            ),
            ("graph.border_margin_px", self.border_margin_px),
            ("graph.min_fiber_length_px", self.min_fiber_length_px),
            ("graph.min_aspect_ratio", self.min_aspect_ratio),
            (
                "graph.uneven_lighting_threshold",
                self.uneven_lighting_threshold,
            ),
            (
                "graph.faint_separation_sigmas",
                self.faint_separation_sigmas,
            ),
            ("graph.faint_seed_sigmas", self.faint_seed_sigmas),
            ("graph.faint_grow_sigmas", self.faint_grow_sigmas),
            ("graph.grasp_offset_um", self.grasp_offset_um),
            ("graph.clearance_radius_um", self.clearance_radius_um),
            (
                "graph.min_graspable_length_um",
                self.min_graspable_length_um,
            ),
            ("graph.min_fiber_length_um", self.min_fiber_length_um),
            ("graph.min_fiber_width_um", self.min_fiber_width_um),
            ("graph.line_width_um", self.line_width_um),
            ("graph.joining_line_width_um", self.joining_line_width_um),
            (
                "graph.hysteresis_weak_fraction",
                self.hysteresis_weak_fraction,
            ),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ConfigError {
                    field,
                    reason: format!("must be a finite number >= 0, got {value}"),
                });
            }
        }
        if self.hysteresis_weak_fraction >= 1.0 {
            return Err(ConfigError {
                field: "graph.hysteresis_weak_fraction",
                reason: format!("must be in [0, 1), got {}", self.hysteresis_weak_fraction),
            });
        }
        let positive = [
            ("graph.max_area_ratio", self.max_area_ratio),
            ("graph.kink_window_px", self.kink_window_px),
            ("graph.width_profile_step_px", self.width_profile_step_px),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError {
                    field,
                    reason: format!("must be a finite number > 0, got {value}"),
                });
            }
        }
        let angles = [
            ("graph.crossing_max_turn_deg", self.crossing_max_turn_deg),
            ("graph.kink_angle_deg", self.kink_angle_deg),
        ];
        for (field, value) in angles {
            if !(value > 0.0 && value <= 180.0) {
                return Err(ConfigError {
                    field,
                    reason: format!("must be in (0, 180] degrees, got {value}"),
                });
            }
        }
        Ok(())
    }
}

/// Detector settings. Missing fields take the defaults documented on each.
///
/// ```
/// use fiber_ends::detector::DetectorConfig;
/// let cfg: DetectorConfig = serde_json::from_str(r#"{"median_window": 51}"#).unwrap();
/// assert_eq!(cfg.median_window, 51);
/// assert_eq!(cfg.min_major_axis_ratio, 0.3);
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Fiber polarity. Default `auto`.
    pub polarity: Polarity,
    /// Side of the square median window used to estimate the background
    /// (paper section 3.5 used 50). `0` turns background correction off
    /// (the default, as in the paper's dry images).
    pub median_window: usize,
    /// Components whose ellipse major axis is under this fraction of the
    /// largest one are dropped (paper section 3.1). Default `0.3`. Paper method only: the
    /// graph method judges each object by its own length and shape
    /// ([`GraphParams::min_fiber_length_px`]).
    pub min_major_axis_ratio: f64,
    /// Components with fewer pixels than this are dropped before the ratio
    /// rule, so a lone speck never sets the scale. Default `0` (the paper has no such rule).
    pub min_object_pixels: usize,
    /// End selection method. Default `paper`.
    pub method: Method,
    /// Settings of the `graph` method.
    pub graph: GraphParams,
    /// Size of a pixel in the object plane, meters, when the adapter running the detector knows
    /// it (a calibration, the node's `meters_per_pixel`, `detect --meters-per-pixel`); the
    /// micrometer settings of [`GraphParams`] apply only with it. Not read from config files.
    #[serde(skip)]
    pub meters_per_pixel: Option<f64>,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            polarity: Polarity::Auto,
            median_window: 0,
            min_major_axis_ratio: 0.3,
            min_object_pixels: 0,
            method: Method::default(),
            graph: GraphParams::default(),
            meters_per_pixel: None,
        }
    }
}

/// A setting outside the range the detector can work with.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("invalid detector setting `{field}`: {reason}")]
pub struct ConfigError {
    pub field: &'static str,
    pub reason: String,
}

impl DetectorConfig {
    /// Checks ranges; the node uses this to refuse a bad parameter and keep the old value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(0.0..=1.0).contains(&self.min_major_axis_ratio) {
            return Err(ConfigError {
                field: "min_major_axis_ratio",
                reason: format!("must be in [0, 1], got {}", self.min_major_axis_ratio),
            });
        }
        if self.median_window > 1001 {
            return Err(ConfigError {
                field: "median_window",
                reason: format!("must be at most 1001, got {}", self.median_window),
            });
        }
        if let Some(scale) = self.meters_per_pixel {
            if !(scale.is_finite() && scale > 0.0) {
                return Err(ConfigError {
                    field: "meters_per_pixel",
                    reason: format!("must be finite and positive, got {scale}"),
                });
            }
        }
        self.graph.validate()
    }
}
