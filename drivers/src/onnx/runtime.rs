//! Finding the ONNX Runtime library and starting the process's one ONNX Runtime environment.
//!
//! The library comes from the PyPI `onnxruntime` wheel, which the project's `./setup` unpacks
//! into `.deps/python` in the checkout. Where to look is the caller's to say ([`LibrarySearch`]):
//! a file named outright (the `ORT_DYLIB_PATH` variable, ort's own convention), else the wheel's
//! folder in the working directory or in any folder above the running executable, which finds
//! the checkout from `target/<profile>/vader` and from the test binaries in `target/*/deps`
//! alike. Nothing is compiled in from the machine the build ran on.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use ort::environment::Environment;
use thiserror::Error;

/// The ONNX Runtime release the project installs (ort 2.0.0-rc.15 with `api-31` needs >= 1.31).
pub const ONNX_RUNTIME_VERSION: &str = "1.31.1";

/// Where `./setup` puts the wheel's library, relative to the checkout.
pub const WHEEL_LIBRARY_DIR: &str = ".deps/python/onnxruntime/capi";

/// The ONNX Runtime library could not be found or loaded.
#[derive(Debug, Clone, Error)]
pub enum RuntimeError {
    /// The library file named outright is not there.
    #[error(
        "{}={}: no such file; point it at libonnxruntime.so, or leave it out to use the copy ./setup installs",
        named_by,
        path.display()
    )]
    NotAFile {
        /// What named it: `ORT_DYLIB_PATH` or a command-line option.
        named_by: &'static str,
        /// The path given.
        path: PathBuf,
    },
    /// No folder searched holds the library.
    #[error(
        "no libonnxruntime in {}; run ./setup (or `python3 -m pip install --target .deps/python --no-deps onnxruntime=={ONNX_RUNTIME_VERSION}` in the checkout), or set ORT_DYLIB_PATH to the library file",
        looked.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
    )]
    NotFound {
        /// The folders searched, in order.
        looked: Vec<PathBuf>,
    },
    /// The library is there but ONNX Runtime did not start from it.
    #[error("{}: ONNX Runtime did not start: {source}", path.display())]
    Start {
        /// The library file.
        path: PathBuf,
        /// ort's error (shared: the failed start is remembered for the process).
        #[source]
        source: Arc<dyn std::error::Error + Send + Sync>,
    },
}

/// Where to look for the ONNX Runtime library.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LibrarySearch {
    /// A library file named outright, and what named it; searched alone when given.
    pub file: Option<(&'static str, PathBuf)>,
    /// Folders searched in order for `libonnxruntime.so*` (or the macOS and Windows names).
    pub dirs: Vec<PathBuf>,
}

impl LibrarySearch {
    /// The search the environment describes: `ORT_DYLIB_PATH` when set, else the wheel's folder
    /// under the working directory and under each folder above the running executable.
    pub fn from_env() -> LibrarySearch {
        let file = std::env::var_os("ORT_DYLIB_PATH").map(|p| ("ORT_DYLIB_PATH", PathBuf::from(p)));
        let mut roots: Vec<PathBuf> = std::env::current_dir().into_iter().collect();
        if let Ok(exe) = std::env::current_exe() {
            roots.extend(exe.ancestors().skip(1).map(Path::to_path_buf));
        }
        let mut dirs: Vec<PathBuf> = Vec::new();
        for dir in roots.iter().map(|root| root.join(WHEEL_LIBRARY_DIR)) {
            if !dirs.contains(&dir) {
                dirs.push(dir);
            }
        }
        LibrarySearch { file, dirs }
    }

    /// Only this library file, named by `named_by` (for the error if it is not there).
    pub fn file(named_by: &'static str, path: PathBuf) -> LibrarySearch {
        LibrarySearch {
            file: Some((named_by, path)),
            dirs: Vec::new(),
        }
    }

    /// The library's path: the named file if there is one, else the newest-named library in the
    /// first folder that has one.
    pub fn find(&self) -> Result<PathBuf, RuntimeError> {
        if let Some((named_by, path)) = &self.file {
            return if path.is_file() {
                Ok(path.clone())
            } else {
                Err(RuntimeError::NotAFile {
                    named_by,
                    path: path.clone(),
                })
            };
        }
        self.dirs
            .iter()
            .find_map(|d| library_in(d))
            .ok_or_else(|| RuntimeError::NotFound {
                looked: self.dirs.clone(),
            })
    }
}

/// The ONNX Runtime library in `dir`, the last by name when there are several versions.
fn library_in(dir: &Path) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n.starts_with("libonnxruntime.so")
                    || n == "onnxruntime.dll"
                    || n.starts_with("libonnxruntime.") && n.ends_with(".dylib")
            })
        })
        .collect();
    found.sort();
    found.pop()
}

static SEARCH: OnceLock<LibrarySearch> = OnceLock::new();
static ENVIRONMENT: OnceLock<Result<Environment, RuntimeError>> = OnceLock::new();

/// Sets where the process looks for the library (a command-line option, say) in place of
/// [`LibrarySearch::from_env`]. Only the first call counts, and only before the first model
/// loads: ONNX Runtime starts once per process. Returns whether this search was taken.
pub fn configure(search: LibrarySearch) -> bool {
    ENVIRONMENT.get().is_none() && SEARCH.set(search).is_ok()
}

/// The process's ONNX Runtime environment, started on the first call from the library the
/// configured search finds ([`configure`], else the environment's); later calls return that
/// first outcome.
pub fn environment() -> Result<&'static Environment, RuntimeError> {
    ENVIRONMENT
        .get_or_init(|| {
            let path = match SEARCH.get() {
                Some(search) => search.find(),
                None => LibrarySearch::from_env().find(),
            }?;
            let failed = |source: Arc<dyn std::error::Error + Send + Sync>| RuntimeError::Start {
                path: path.clone(),
                source,
            };
            ort::init_from(&path)
                .map_err(|e| failed(Arc::new(e)))?
                .with_name("vader")
                .build()
                .map_err(|e| failed(Arc::new(e)))
        })
        .as_ref()
        .map_err(Clone::clone)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_named_file_that_is_not_there_is_refused_by_name() {
        let search = LibrarySearch::file(
            "--onnx-runtime",
            PathBuf::from("/nonexistent/libonnxruntime.so"),
        );
        match search.find() {
            Err(RuntimeError::NotAFile { named_by, path }) => {
                assert_eq!(named_by, "--onnx-runtime");
                assert_eq!(path, Path::new("/nonexistent/libonnxruntime.so"));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn folders_are_searched_in_order_and_the_newest_library_wins() {
        let root = vader_testkit::scratch("onnx-search");
        let (empty, older, newer) = (root.join("empty"), root.join("a"), root.join("b"));
        for dir in [&empty, &older, &newer] {
            std::fs::create_dir_all(dir).unwrap();
        }
        std::fs::write(older.join("libonnxruntime.so.1.30.0"), b"").unwrap();
        std::fs::write(older.join("libonnxruntime.so.1.31.1"), b"").unwrap();
        std::fs::write(newer.join("libonnxruntime.so.1.32.0"), b"").unwrap();
        std::fs::write(empty.join("README.txt"), b"").unwrap();
        let search = LibrarySearch {
            file: None,
            dirs: vec![root.join("missing"), empty.clone(), older.clone(), newer],
        };
        assert_eq!(
            search.find().unwrap(),
            older.join("libonnxruntime.so.1.31.1")
        );
        let nowhere = LibrarySearch {
            file: None,
            dirs: vec![empty.clone()],
        };
        match nowhere.find() {
            Err(RuntimeError::NotFound { looked }) => assert_eq!(looked, vec![empty]),
            other => panic!("{other:?}"),
        }
        std::fs::remove_dir_all(&root).ok();
    }

    #[test]
    fn the_environment_search_finds_the_checkout_above_the_test_binary() {
        let checkout = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
        let wheel = std::fs::canonicalize(checkout)
            .unwrap()
            .join(WHEEL_LIBRARY_DIR);
        let search = LibrarySearch::from_env();
        assert!(
            search.dirs.contains(&wheel),
            "{wheel:?} not in {:?}",
            search.dirs
        );
    }
}
