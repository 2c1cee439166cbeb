//! The trainer (feature `train`): the CXA-Transformer in burn on the ndarray
//! backend, its training loop and the export to the model file the runtime
//! loads. Nothing here is compiled into the runtime binary; it must not
//! import `runtime`, `guide` or `output`, and no other module imports it.

pub mod ablate;
pub(crate) mod baselines;
pub mod cli;
pub mod eval;
pub mod export;
pub mod features;
pub mod fit;
pub(crate) mod metrics;
pub mod model;
pub mod people;
pub mod scene_ae;
pub mod sha256;
pub mod tools;

/// The training backend: burn's ndarray CPU backend (what the tests use).
pub type Backend = burn::backend::NdArray<f32>;
pub type AutodiffBackend = burn::backend::Autodiff<Backend>;

/// The optional faster training backend (feature `train-tch`): burn's
/// LibTorch backend on the CPU, linked against the libtorch of a PyTorch
/// install (`scripts/train-fast-setup.sh`, `docs/trainer-speed.md`).
#[cfg(feature = "train-tch")]
pub type TchBackend = burn::backend::LibTorch<f32>;
#[cfg(feature = "train-tch")]
pub type TchAutodiff = burn::backend::Autodiff<TchBackend>;

/// Which backend `fit::Run::train` trains the CXA-Transformer on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BackendKind {
    /// burn's ndarray backend (always built; the default).
    #[default]
    NdArray,
    /// burn's LibTorch backend (feature `train-tch`).
    #[cfg(feature = "train-tch")]
    Tch,
}

impl BackendKind {
    /// `ndarray` or `tch` (the latter only in a build with `train-tch`).
    pub(crate) fn parse(name: &str) -> Result<BackendKind, String> {
        match name {
            "ndarray" => Ok(BackendKind::NdArray),
            #[cfg(feature = "train-tch")]
            "tch" | "libtorch" => Ok(BackendKind::Tch),
            #[cfg(not(feature = "train-tch"))]
            "tch" | "libtorch" => Err(
                "backend `tch` needs a build with `--features train-tch` (docs/trainer-speed.md)"
                    .into(),
            ),
            other => Err(format!("unknown backend `{other}` (ndarray, tch)")),
        }
    }
}

static SELECTED: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// Chooses the backend every later `fit::Run::train` in this process uses
/// (over the environment variable `EGONAV_TRAIN_BACKEND`).
pub fn select_backend(kind: BackendKind) {
    let code = match kind {
        BackendKind::NdArray => 1,
        #[cfg(feature = "train-tch")]
        BackendKind::Tch => 2,
    };
    SELECTED.store(code, std::sync::atomic::Ordering::Relaxed);
}

/// The backend `fit::Run::train` uses: the one [`select_backend`] chose, else
/// the environment variable `EGONAV_TRAIN_BACKEND` (`ndarray`, `tch`), else
/// ndarray. An unknown or unbuilt backend is an error.
pub(crate) fn selected_backend() -> Result<BackendKind, String> {
    match SELECTED.load(std::sync::atomic::Ordering::Relaxed) {
        1 => Ok(BackendKind::NdArray),
        #[cfg(feature = "train-tch")]
        2 => Ok(BackendKind::Tch),
        _ => match std::env::var("EGONAV_TRAIN_BACKEND") {
            Ok(v) if !v.is_empty() => {
                BackendKind::parse(&v).map_err(|e| format!("EGONAV_TRAIN_BACKEND: {e}"))
            }
            _ => Ok(BackendKind::NdArray),
        },
    }
}
