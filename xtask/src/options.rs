//! What `cargo xtask reproduce` is asked to do: tables, dataset, scale, output folder and seed.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

/// One of the paper's tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum TableId {
    /// Table 2: CSGN against the baselines, FID and IS in the three protocols.
    Table2,
    /// Table 3: the length-scale rules of the GP prior.
    Table3,
    /// Table 4: the six generator designs, with parameter counts.
    Table4,
    /// Not in the paper: action-conditioned CSGN (projection critic and auxiliary classifier) against
    /// the held-out real clips on the metrics of conditional generation (`conditional`).
    Conditional,
}

impl TableId {
    /// Every table of the default run: the paper's three, in its order, then the conditional one.
    pub const ALL: [TableId; 4] = [TableId::Table2, TableId::Table3, TableId::Table4, TableId::Conditional];

    /// The table's number in the paper (`None` for the conditional table, which the paper lacks).
    pub fn number(self) -> Option<u8> {
        match self {
            TableId::Table2 => Some(2),
            TableId::Table3 => Some(3),
            TableId::Table4 => Some(4),
            TableId::Conditional => None,
        }
    }

    /// Whether the table is one of the paper's (2, 3 or 4).
    pub fn in_paper(self) -> bool {
        self.number().is_some()
    }

    /// The file stem of the table's CSV and JSON files (`table2`, ..., `conditional`).
    pub fn stem(self) -> String {
        match self.number() {
            Some(n) => format!("table{n}"),
            None => "conditional".to_string(),
        }
    }

    /// Parses a comma-separated list such as `2,3,4` (duplicates dropped, sorted).
    pub fn parse_list(list: &str) -> Result<Vec<TableId>> {
        let mut tables = Vec::new();
        for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            tables.push(match item {
                "2" => TableId::Table2,
                "3" => TableId::Table3,
                "4" => TableId::Table4,
                "conditional" => TableId::Conditional,
                other => bail!(
                    "--table: unknown table `{other}`; the paper's tables are 2, 3 and 4, and `conditional` \
                     is the action-conditioned one"
                ),
            });
        }
        if tables.is_empty() {
            bail!("--table: name at least one table (2, 3, 4 or conditional)");
        }
        tables.sort();
        tables.dedup();
        Ok(tables)
    }
}

impl fmt::Display for TableId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.number() {
            Some(n) => write!(f, "Table {n}"),
            None => write!(f, "Conditional table"),
        }
    }
}

/// Where the motion data comes from.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum DatasetArg {
    /// The embedded synthetic NTU-25 action data of csgn-data (no download).
    Synthetic,
    /// NTU RGB+D: a folder of raw `.skeleton` files or of ST-GCN's preprocessed `xsub` files.
    Ntu(PathBuf),
    /// A folder of BVH files (long sequences, split in halves as the paper's MikuDance).
    Bvh(PathBuf),
    /// A folder that `csgn data convert-mmd` wrote (`index.json`, mmd46 quaternions), split in halves
    /// by the paper's MikuDance protocol.
    Mmd(PathBuf),
}

impl DatasetArg {
    /// A short name for reports: `synthetic`, `ntu`, `bvh`, `mmd`.
    pub fn kind(&self) -> &'static str {
        match self {
            DatasetArg::Synthetic => "synthetic",
            DatasetArg::Ntu(_) => "ntu",
            DatasetArg::Bvh(_) => "bvh",
            DatasetArg::Mmd(_) => "mmd",
        }
    }

    /// Whether the paper's MikuDance columns (long dances) are the closer comparison than NTU's.
    pub fn compares_with_mikudance(&self) -> bool {
        matches!(self, DatasetArg::Bvh(_) | DatasetArg::Mmd(_))
    }
}

impl FromStr for DatasetArg {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<DatasetArg> {
        if s == "synthetic" {
            return Ok(DatasetArg::Synthetic);
        }
        if let Some(path) = s.strip_prefix("ntu:") {
            return Ok(DatasetArg::Ntu(PathBuf::from(path)));
        }
        if let Some(path) = s.strip_prefix("bvh:") {
            return Ok(DatasetArg::Bvh(PathBuf::from(path)));
        }
        if let Some(path) = s.strip_prefix("mmd:") {
            let index = Path::new(path).join(csgn_mmd::INDEX_FILE);
            if !index.is_file() {
                bail!(
                    "--dataset mmd:{path}: {} not found; write the folder with `csgn data convert-mmd --model \
                     MODEL.pmd --motions VMD_DIR --out {path}`",
                    index.display()
                );
            }
            return Ok(DatasetArg::Mmd(PathBuf::from(path)));
        }
        bail!("--dataset: expected `synthetic`, `ntu:PATH`, `bvh:DIR` or `mmd:DIR`, got `{s}`")
    }
}

impl fmt::Display for DatasetArg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DatasetArg::Synthetic => write!(f, "synthetic"),
            DatasetArg::Ntu(p) => write!(f, "ntu:{}", p.display()),
            DatasetArg::Bvh(p) => write!(f, "bvh:{}", p.display()),
            DatasetArg::Mmd(p) => write!(f, "mmd:{}", p.display()),
        }
    }
}

/// How much compute the reproduction spends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Scale {
    /// A smoke run for CI on a reduced table set (a few minutes).
    Quick,
    /// The README's main job: the tiny preset at the learning-curve study's budget (about 4 hours
    /// for Tables 2 to 4 on a 2-core machine).
    Default,
    /// The paper's model size, epochs and N = M = 1000 (days to weeks on a CPU).
    Paper,
}

impl Scale {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Scale::Quick => "quick",
            Scale::Default => "default",
            Scale::Paper => "paper",
        }
    }
}

impl FromStr for Scale {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Scale> {
        match s {
            "quick" => Ok(Scale::Quick),
            "default" => Ok(Scale::Default),
            "paper" => Ok(Scale::Paper),
            other => bail!("--scale: expected quick, default or paper, got `{other}`"),
        }
    }
}

impl fmt::Display for Scale {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Everything `reproduce` needs to know.
#[derive(Debug, Clone, PartialEq)]
pub struct ReproduceOptions {
    /// The tables to produce.
    pub tables: Vec<TableId>,
    /// The data.
    pub dataset: DatasetArg,
    /// The compute scale.
    pub scale: Scale,
    /// The output folder (`target/repro`).
    pub out: PathBuf,
    /// The master seed every random choice flows from.
    pub seed: u64,
    /// Training runs per generator row, `K` (`--repeats`): repeat `r` trains with the seed
    /// [`crate::plan::repeat_seed`]`(seed, r)`; cells are the mean ± sample standard deviation over the
    /// repeats when `K > 1`. 1 is the plain reproduction.
    pub repeats: usize,
    /// Confirms a long run (`--scale paper` refuses to start without it).
    pub yes: bool,
    /// Stop after this many generator training steps in this invocation, checkpointed; a later
    /// invocation resumes (used to test resumption, and to spread a long run over sessions).
    pub max_steps: Option<u64>,
    /// Draw the progress display.
    pub progress: bool,
    /// Print the plan and the estimate, then stop.
    pub dry_run: bool,
    /// The command line recorded in the report.
    pub command: Vec<String>,
    /// Train the CSGN runs on MPI ranks in a child process (`--mpi K`) instead of in this one.
    pub mpi: Option<MpiTraining>,
}

/// How `reproduce --mpi K` trains a CSGN run: `LAUNCHER -n K BINARY resume RUN_DIR --no-progress`
/// (`-n` is the rank count of Open MPI's and MPICH's `mpirun` and of Slurm's `srun`),
/// after this process has started the run folder (configuration, step-0 state and checkpoint), so
/// that the folder is the one in-process training makes. Baselines, the classifier and every
/// evaluation stay in this process.
#[derive(Debug, Clone, PartialEq)]
pub struct MpiTraining {
    /// The ranks, `K`.
    pub ranks: usize,
    /// A `csgn` built with `--features mpi`.
    pub binary: PathBuf,
    /// The launcher and its own arguments (`mpirun`, `mpirun --allow-run-as-root`, `srun`).
    pub launcher: Vec<String>,
}

impl MpiTraining {
    /// The command that trains the run in `run_dir` from its newest checkpoint to its last step.
    pub fn command(&self, run_dir: &Path) -> std::process::Command {
        let mut command = std::process::Command::new(&self.launcher[0]);
        command
            .args(&self.launcher[1..])
            .args(["-n", &self.ranks.to_string()])
            .arg(&self.binary)
            .arg("resume")
            .arg(run_dir)
            .arg("--no-progress");
        command
    }
}

impl ReproduceOptions {
    /// The defaults of the command line: every table, synthetic data, default scale, `target/repro`,
    /// seed 1, one repeat, with progress.
    pub fn new(scale: Scale, out: PathBuf) -> ReproduceOptions {
        ReproduceOptions {
            tables: TableId::ALL.to_vec(),
            dataset: DatasetArg::Synthetic,
            scale,
            out,
            seed: 1,
            repeats: 1,
            yes: false,
            max_steps: None,
            progress: true,
            dry_run: false,
            command: Vec::new(),
            mpi: None,
        }
    }
}
