//! `gestus model inspect`, and the model every command loads.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::output::ignore_broken_pipe;
use gestus_core::animation::DEFAULT_MAX_CANDIDATES_PER_CLASS;
use gestus_core::animation::{ForearmRoll, UnitPool, Wander, ROLL_PER_FLEXION};
use gestus_core::model::Model;

/// The model bundle at `path`, or the built-in model.
pub fn load(path: Option<&Path>) -> Result<Model> {
    Ok(match path {
        Some(path) => Model::load(path)?,
        None => Model::default_model()?,
    })
}

/// The model bundle tools.
#[derive(clap::Subcommand)]
pub enum ModelCommand {
    /// A summary of a model file, or (--json) the whole model as JSON.
    Inspect(InspectArgs),
}

impl ModelCommand {
    pub fn run(&self) -> Result<()> {
        match self {
            ModelCommand::Inspect(args) => inspect(&args.model, args.json),
        }
    }
}

/// The options of `gestus model inspect`.
#[derive(clap::Args)]
pub struct InspectArgs {
    /// The model file (gzip-compressed JSON, see proto/model.schema.json).
    model: PathBuf,
    /// Print the whole model as its documented JSON form instead.
    #[arg(long)]
    json: bool,
}

/// A summary of the model file at `path` on stdout, or (`json`) the whole
/// model as its documented JSON form.
fn inspect(path: &Path, json: bool) -> Result<()> {
    let model = Model::load(path)?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    if json {
        writeln!(out, "{}", model.to_json_string()?)
    } else {
        let bytes = std::fs::metadata(path)
            .with_context(|| format!("{}: cannot read", path.display()))?
            .len();
        let motion = added_motion(&model)?;
        write!(out, "{}", model.summary()).and_then(|()| {
            write!(out, "{motion}")?;
            writeln!(
                out,
                "file size: {:.2} MB ({bytes} bytes)",
                bytes as f64 / 1e6
            )
        })
    }
    .and_then(|()| out.flush())
    .or_else(ignore_broken_pipe)
}

/// Whether the animation adds the forearm's roll and the wander to this
/// model's units, and why ([`ForearmRoll::for_pool`],
/// [`Wander::rms_for_pool`]): two lines.
fn added_motion(model: &Model) -> Result<String> {
    let pool = UnitPool::new(
        &model.pool,
        &model.skeleton,
        DEFAULT_MAX_CANDIDATES_PER_CLASS,
    )?;
    let share = ForearmRoll::new(&model.skeleton, pool.rest_pose(), ROLL_PER_FLEXION)
        .pool_roll_share(&pool);
    let roll = if ForearmRoll::for_pool(&model.skeleton, &pool).is_on() {
        "added as the elbow flexes"
    } else {
        "none added"
    };
    let median = Wander::pool_median_speed_deg_per_s(&model.skeleton, &pool);
    let wander = if Wander::rms_for_pool(&model.skeleton, &pool) > 0.0 {
        "added"
    } else {
        "none added"
    };
    Ok(format!(
        "forearm roll: {roll} (the pool's forearms turn {:.0} % about their own axis)\n\
         wander: {wander} (the pool's upper arms and forearms turn at a median {median:.0} °/s)\n",
        100.0 * share
    ))
}
