//! The processes of a run: one, or the ranks of an `mpirun` job.
//!
//! `spall run` under `mpirun -n N` (OpenMPI, MPICH: any launcher that sets
//! the PMI or PMIx environment) starts MPI and runs one hierarchy over the N
//! ranks; started any other way it is one process and never touches MPI, so
//! a serial run needs no MPI library at run time. Rank 0 is the one that
//! talks to the user: it prints, writes the files, serves the web page and
//! the TUI; the other ranks compute their patches and take part in every
//! collective, silently.

use spall_solver::comm::{Comm, Serial};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Whether this process is rank 0 (or the only one): it alone prints.
static ROOT: AtomicBool = AtomicBool::new(true);

/// Whether this process is the one that prints and writes.
pub fn is_root() -> bool {
    ROOT.load(Ordering::Relaxed)
}

/// `eprintln!` on rank 0 only.
#[macro_export]
macro_rules! say {
    ($($t:tt)*) => {
        if $crate::ranks::is_root() {
            eprintln!($($t)*);
        }
    };
}

/// The environment variables by which MPI launchers tell a process its
/// world size: OpenMPI's mpirun, MPICH's Hydra and Slurm's PMI-2.
const LAUNCHER_SIZE: [&str; 2] = ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"];

/// Variables a launcher sets without a world size (PMIx under Slurm's
/// `srun --mpi=pmix`, PMI-1).
const LAUNCHER_RANK: [&str; 3] = ["PMIX_RANK", "PMI_RANK", "OMPI_COMM_WORLD_RANK"];

/// Whether an MPI launcher started this process, and the world size if it
/// said (`Some(None)`: launched, size not announced).
fn launched() -> Option<Option<usize>> {
    let size = LAUNCHER_SIZE
        .iter()
        .find_map(|k| std::env::var(k).ok()?.trim().parse().ok());
    if size.is_some() || LAUNCHER_RANK.iter().any(|k| std::env::var_os(k).is_some()) {
        Some(size)
    } else {
        None
    }
}

/// The processes of this run, and the MPI environment while it lasts.
pub struct Ranks {
    /// The communicator the solver uses.
    pub comm: Arc<dyn Comm>,
    #[cfg(feature = "mpi")]
    _universe: Option<mpi::environment::Universe>,
}

impl Ranks {
    /// One process, no MPI.
    pub fn serial() -> Self {
        Ranks {
            comm: Arc::new(Serial),
            #[cfg(feature = "mpi")]
            _universe: None,
        }
    }

    /// The ranks of this job: MPI's world when started by an MPI launcher,
    /// else one process. Fails when a launcher asked for several ranks and
    /// this build has no MPI, or MPI cannot start as the solver needs it.
    pub fn start() -> Result<Self, String> {
        let Some(size) = launched() else {
            return Ok(Self::serial());
        };
        #[cfg(feature = "mpi")]
        {
            use mpi::Threading;
            // The solver calls MPI from its driver thread, which is not the
            // main thread: at least `Serialized` is needed.
            let (universe, provided) = mpi::initialize_with_threading(Threading::Multiple)
                .ok_or("MPI was initialised twice")?;
            if !matches!(provided, Threading::Serialized | Threading::Multiple) {
                return Err(format!(
                    "this MPI library offers only {provided:?} threading; spall needs Serialized \
                     (its solver thread calls MPI)"
                ));
            }
            // Counted, for the summary's communication figures.
            let comm = spall_solver::comm::Metered::new(spall_solver::comm::mpi::MpiComm::world(
                &universe,
            ));
            if let Some(n) = size
                && n != comm.size()
            {
                return Err(format!(
                    "the launcher announced {n} ranks but MPI's world has {} (is this spall \
                     built against the launcher's MPI library?)",
                    comm.size()
                ));
            }
            ROOT.store(comm.rank() == 0, Ordering::Relaxed);
            Ok(Ranks {
                comm: Arc::new(comm),
                _universe: Some(universe),
            })
        }
        #[cfg(not(feature = "mpi"))]
        {
            if size != Some(1) {
                let ranks = size.map_or("several".to_string(), |n| n.to_string());
                return Err(format!(
                    "started by an MPI launcher with {ranks} ranks, but this spall was built \
                     without MPI (--no-default-features): rebuild with the default features"
                ));
            }
            Ok(Self::serial())
        }
    }

    /// Whether this process is rank 0.
    pub fn root(&self) -> bool {
        self.comm.rank() == 0
    }
}
