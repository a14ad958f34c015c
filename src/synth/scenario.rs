//! The named scenarios and the imaging conditions each one draws from.

use std::fmt;
use std::str::FromStr;

/// A kind of synthetic image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Scenario {
    /// Dry fibers, gently curved (straight-ish), even lighting.
    DryStraight,
    /// Dry fibers, strongly curled: U-shapes, hooks, S-shapes, near-loops.
    DryCurved,
    /// Fibers in a water droplet: a smooth illumination gradient of 30-60 %
    /// depth and bright specular reflections; the fibers are as in the dry state.
    Wet,
    /// Fibers crossing or touching each other.
    Crossing,
    /// Fibers cut by the image border.
    Border,
    /// Light fibers on a dark background.
    Inverted,
    /// Faint fibers (absorbance 7-20 % of the background) in a noisy image.
    LowContrast,
}

impl Scenario {
    pub const ALL: [Scenario; 7] = [
        Scenario::DryStraight,
        Scenario::DryCurved,
        Scenario::Wet,
        Scenario::Crossing,
        Scenario::Border,
        Scenario::Inverted,
        Scenario::LowContrast,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Scenario::DryStraight => "dry_straight",
            Scenario::DryCurved => "dry_curved",
            Scenario::Wet => "wet",
            Scenario::Crossing => "crossing",
            Scenario::Border => "border",
            Scenario::Inverted => "inverted",
            Scenario::LowContrast => "low_contrast",
        }
    }

    /// A stable number per scenario, part of each image's seed.
    pub(crate) fn code(self) -> u64 {
        Scenario::ALL
            .iter()
            .position(|&s| s == self)
            .map_or(0, |i| i as u64 + 1)
    }

    /// Parses `NAME` or `all` into the list of scenarios it means.
    ///
    /// ```
    /// use fiber_ends::synth::Scenario;
    /// assert_eq!(Scenario::parse_list("wet").unwrap(), vec![Scenario::Wet]);
    /// assert_eq!(Scenario::parse_list("all").unwrap().len(), 7);
    /// assert!(Scenario::parse_list("soggy").is_err());
    /// ```
    pub fn parse_list(text: &str) -> Result<Vec<Scenario>, UnknownScenario> {
        if text == "all" {
            Ok(Scenario::ALL.to_vec())
        } else {
            text.parse().map(|s| vec![s])
        }
    }

    pub(crate) fn look(self) -> Look {
        let dry = Look {
            curl: CurlMix::Gentle,
            fibers: (2, 6),
            absorbance: (0.35, 0.70),
            background: (170.0, 215.0),
            vignetting: (0.03, 0.10),
            gradient: (0.0, 0.04),
            droplet_depth: None,
            reflections: false,
            inverted: false,
            read_noise: (1.2, 2.2),
            shot_gain: (0.015, 0.035),
            blur: (0.55, 0.85),
            defocus: (0.3, 0.9),
            trash: (2, 10),
            fines: (2, 8),
            dust: (0, 2),
            placement: Placement::Apart,
        };
        match self {
            Scenario::DryStraight => Look {
                curl: CurlMix::Straight,
                ..dry
            },
            Scenario::DryCurved => Look {
                curl: CurlMix::Curled,
                fibers: (2, 5),
                ..dry
            },
            Scenario::Wet => Look {
                droplet_depth: Some((0.30, 0.60)),
                reflections: true,
                vignetting: (0.0, 0.05),
                blur: (0.7, 1.1),
                ..dry
            },
            Scenario::Crossing => Look {
                fibers: (3, 5),
                placement: Placement::Crossing,
                ..dry
            },
            Scenario::Border => Look {
                placement: Placement::Border,
                ..dry
            },
            Scenario::Inverted => Look {
                inverted: true,
                background: (25.0, 50.0),
                ..dry
            },
            Scenario::LowContrast => Look {
                absorbance: (0.07, 0.20),
                read_noise: (2.5, 4.0),
                shot_gain: (0.03, 0.06),
                dust: (1, 4),
                ..dry
            },
        }
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A scenario name that does not exist.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown scenario `{0}` (expected all, dry_straight, dry_curved, wet, crossing, border, inverted or low_contrast)")]
pub struct UnknownScenario(pub String);

impl FromStr for Scenario {
    type Err = UnknownScenario;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Scenario::ALL
            .iter()
            .copied()
            .find(|sc| sc.name() == s)
            .ok_or_else(|| UnknownScenario(s.to_string()))
    }
}

/// How curved the centrelines of a scenario are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum CurlMix {
    /// Total turning mostly under ~30 degrees.
    Straight,
    /// Mostly gentle curves, a fifth of the fibers clearly bent.
    Gentle,
    /// U-shapes, hooks, S-shapes and near-loops.
    Curled,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Placement {
    /// Inside the frame, not touching each other.
    Apart,
    /// Inside the frame, most fibers crossing or touching another.
    Crossing,
    /// About half of the fibers cut by the border.
    Border,
}

/// The ranges one scenario's images are drawn from. Intensities are in 8-bit
/// units (a 16-bit image is the same scene scaled by 257).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Look {
    pub curl: CurlMix,
    pub fibers: (usize, usize),
    /// Fraction of the light a fiber's wall absorbs (transmitted light).
    pub absorbance: (f64, f64),
    /// Background level at the brightest point of the illumination.
    pub background: (f64, f64),
    /// Relative fall-off from the optical axis to the corners.
    pub vignetting: (f64, f64),
    /// Relative linear gradient across the frame.
    pub gradient: (f64, f64),
    /// Depth of the droplet's illumination gradient, (max - min) / max.
    pub droplet_depth: Option<(f64, f64)>,
    pub reflections: bool,
    pub inverted: bool,
    /// Sensor read noise, DN (8-bit).
    pub read_noise: (f64, f64),
    /// Shot noise: variance per DN of signal.
    pub shot_gain: (f64, f64),
    /// Optics blur (Gaussian sigma, px) of the whole image.
    pub blur: (f64, f64),
    /// Extra edge blur per fiber (out of the focal plane), px.
    pub defocus: (f64, f64),
    pub trash: (usize, usize),
    pub fines: (usize, usize),
    pub dust: (usize, usize),
    pub placement: Placement,
}
