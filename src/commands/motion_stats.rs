//! `gestus motion-stats A.bvh [--against B.bvh] [--svg OUT.svg] [--units
//! cm|m]`: the arm-motion figures of [`gestus_train::eval::motion`] for one motion,
//! or two and their ratios, as a Markdown table on stdout; with `--svg`,
//! the speed distributions and a strip of the wrists over the first 10 s.
//! Either motion may be an SMPL-X `.npz` (BEAT2), read by its extension on
//! gestus's SMPL-X template ([`gestus_core::mocap::smplx`]).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::output::ignore_broken_pipe;
use gestus_core::mocap::{read_motion, JointMap};
use gestus_train::eval::motion::{
    markdown, write_svg, ArmTracks, MotionStats, Plotted, Speeds, Units,
};

/// The options of `gestus motion-stats`.
#[derive(clap::Args)]
pub struct MotionStatsArgs {
    /// The motion: BVH (the arm joints are found by name) or SMPL-X .npz
    /// (BEAT2; on gestus's SMPL-X template skeleton), by extension.
    input: PathBuf,
    /// A second motion to compare with: adds its column and the ratios A/B.
    #[arg(long)]
    against: Option<PathBuf>,
    /// Also write an SVG: the speed distributions side by side and the
    /// wrists' height and forward position over the first 10 s.
    #[arg(long)]
    svg: Option<PathBuf>,
    /// The BVH's length unit, cm or m [default: inferred from each skeleton:
    /// an upper arm plus forearm longer than 5 units is in cm]
    #[arg(long)]
    units: Option<Units>,
}

/// One motion read and measured.
struct Measured {
    name: String,
    tracks: ArmTracks,
    speeds: Speeds,
    stats: MotionStats,
}

/// Reads the motion (BVH or `.npz`) at `path` and takes its figures; errors
/// name the file.
fn measure(path: &Path, units: Option<Units>) -> Result<Measured> {
    let bvh = read_motion(path)?;
    let map = JointMap::detect(bvh.skeleton())
        .map_err(gestus_train::eval::motion::MotionError::from)
        .with_context(|| path.display().to_string())?;
    let tracks =
        ArmTracks::from_bvh(&bvh, &map, units).with_context(|| path.display().to_string())?;
    let speeds = Speeds::from_tracks(&tracks);
    let stats = MotionStats::from_speeds(&speeds);
    // The file's name only: a path would carry the machine's folders into
    // the table and the SVG.
    let name = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    Ok(Measured {
        name,
        tracks,
        speeds,
        stats,
    })
}

/// Prints the table for `options`, and writes the SVG if asked.
pub fn run(options: &MotionStatsArgs) -> Result<()> {
    let mut motions = vec![measure(&options.input, options.units)?];
    if let Some(b) = &options.against {
        motions.push(measure(b, options.units)?);
    }
    if let Some(svg) = &options.svg {
        let plotted: Vec<Plotted<'_>> = motions
            .iter()
            .map(|m| Plotted {
                name: &m.name,
                tracks: &m.tracks,
                speeds: &m.speeds,
            })
            .collect();
        write_svg(svg, &plotted)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("{}: cannot write", svg.display()))?;
    }
    let table: Vec<(&str, &MotionStats)> = motions
        .iter()
        .map(|m| (m.name.as_str(), &m.stats))
        .collect();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    out.write_all(markdown(&table).as_bytes())
        .and_then(|()| out.flush())
        .or_else(ignore_broken_pipe)
}
