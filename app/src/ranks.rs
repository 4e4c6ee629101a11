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
/// world size (OpenMPI, PMIx, MPICH/Hydra and Slurm's PMI).
const LAUNCHER_SIZE: [&str; 4] = [
    "OMPI_COMM_WORLD_SIZE",
    "PMIX_SIZE",
    "PMI_SIZE",
    "MPI_LOCALNRANKS",
];

/// The world size a launcher announced, if this process was started by one.
fn launched_size() -> Option<usize> {
    LAUNCHER_SIZE
        .iter()
        .find_map(|k| std::env::var(k).ok()?.trim().parse().ok())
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
        let Some(size) = launched_size() else {
            return Ok(Self::serial());
        };
        #[cfg(feature = "mpi")]
        {
            use mpi::Threading;
            let _ = size;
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
            ROOT.store(comm.rank() == 0, Ordering::Relaxed);
            Ok(Ranks {
                comm: Arc::new(comm),
                _universe: Some(universe),
            })
        }
        #[cfg(not(feature = "mpi"))]
        {
            if size > 1 {
                return Err(format!(
                    "started by an MPI launcher with {size} ranks, but this spall was built \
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
