//! `covsim.Scene`: a validated scene, which keeps the TOML document it was
//! read from. Overrides edit that document with the dotted keys of the
//! sweep files (`covsim::scene::overrides`) and validate it again, so a
//! scene from Python is always one that `covsim check` accepts.

use std::path::{Path, PathBuf};

use covsim::scene::Scene;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyMapping};

use crate::convert::{bad_arg, json_to_py, to_py, to_toml, toml_to_py};

/// A validated scene and the TOML document it came from.
///
/// Build one with ``Scene.from_file(path)`` or ``Scene.from_toml(text)``;
/// derive others with ``scene.with_overrides({...})``. Scenes are
/// immutable values.
#[pyclass(name = "Scene", module = "covsim", frozen)]
#[derive(Clone)]
pub struct PyScene {
    pub scene: Scene,
}

/// The value at dotted `key` of a TOML document (numbers select array
/// elements from 1, as in `covsim::scene::overrides`).
fn lookup<'a>(doc: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut segs = key.split('.');
    let mut cur = doc.get(segs.next()?)?;
    for seg in segs {
        cur = match cur {
            toml::Value::Table(t) => t.get(seg)?,
            toml::Value::Array(a) => {
                let n: usize = seg.parse().ok()?;
                a.get(n.checked_sub(1)?)?
            }
            _ => return None,
        };
    }
    Some(cur)
}

#[pymethods]
impl PyScene {
    /// Read and validate a scene file. ``coverage.initial`` is resolved
    /// against the file's folder. Raises ``InputError`` (a ``ValueError``)
    /// naming the file and the key, as ``covsim check`` does.
    #[staticmethod]
    fn from_file(py: Python<'_>, path: PathBuf) -> PyResult<PyScene> {
        let scene = Scene::load(&path).map_err(|e| to_py(py, e))?;
        Ok(PyScene { scene })
    }

    /// Parse and validate scene TOML text. ``origin`` names the text in
    /// errors and is the folder base of ``coverage.initial``.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_toml(py: Python<'_>, text: &str, origin: &str) -> PyResult<PyScene> {
        let scene = Scene::parse(text, Path::new(origin)).map_err(|e| to_py(py, e))?;
        Ok(PyScene { scene })
    }

    /// A new scene with ``overrides`` applied in order: a mapping from the
    /// dotted keys of sweep files (``"planner.u_max"``,
    /// ``"agent_defaults.range"``, ``"agents.1.gamma"``; numbers select
    /// agents and array elements from 1, as the paper numbers agents and
    /// ``γ1..γ5``: ``agents.1`` is ``uav_0``) to values (numbers, strings,
    /// lists, numpy arrays, dicts for whole tables). Keys ending in ``_deg``
    /// take degrees, as in the file. The result is validated again; an
    /// invalid key or value raises ``InputError`` naming the override's key.
    fn with_overrides(&self, overrides: &Bound<'_, PyAny>) -> PyResult<PyScene> {
        let py = overrides.py();
        let map = overrides.cast::<PyMapping>().map_err(|_| {
            bad_arg(
                py,
                "overrides",
                "expected a mapping of dotted keys to values",
            )
        })?;
        let mut list = Vec::new();
        for item in map.items()?.try_iter()? {
            let (k, v): (String, Bound<'_, PyAny>) = item?.extract().map_err(|_| {
                bad_arg(py, "overrides", "keys must be strings (dotted scene keys)")
            })?;
            if v.is_none() {
                return Err(bad_arg(
                    py,
                    &k,
                    "None is not a TOML value (an override sets a value; a key cannot be removed)",
                ));
            }
            let val = to_toml(&k, &v)?;
            list.push((k, val));
        }
        let scene = self.scene.with_overrides(&list).map_err(|e| to_py(py, e))?;
        Ok(PyScene { scene })
    }

    /// The scene as TOML text: its document with any overrides (comments
    /// dropped, every number exact). ``Scene.from_toml(s.to_toml(), origin)``
    /// gives the same scene, and ``covsim run`` of that text the same run.
    fn to_toml(&self) -> String {
        self.scene.to_toml()
    }

    /// The value the document sets at a dotted key (numbers from 1), or
    /// ``None`` where the file leaves it to its default.
    fn get<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        match lookup(self.scene.document(), key) {
            Some(v) => toml_to_py(py, v),
            None => Ok(py.None().into_bound(py)),
        }
    }

    /// The resolved scene as a dict: every key with its default applied,
    /// angles in radians, agents with ``agent_defaults`` merged in.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let v = serde_json::to_value(&self.scene)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok(json_to_py(py, &v)?.cast_into::<PyDict>()?)
    }

    /// The file (or label) the scene came from.
    #[getter]
    fn source(&self) -> String {
        self.scene.source.display().to_string()
    }

    /// Number of agents.
    #[getter]
    fn n_agents(&self) -> usize {
        self.scene.agents.len()
    }

    /// Time step ``dt``, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.scene.time.dt
    }

    /// Horizon ``time.t_max``, s.
    #[getter]
    fn t_max(&self) -> f64 {
        self.scene.time.t_max
    }

    /// Target coverage ``C*``.
    #[getter]
    fn target(&self) -> f64 {
        self.scene.target
    }

    /// RNG seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.scene.seed
    }

    /// Voxel edge ``h``, m.
    #[getter]
    fn voxel(&self) -> f64 {
        self.scene.domain.voxel
    }

    /// Lower corner of the domain, m.
    #[getter]
    fn domain_min(&self) -> (f64, f64, f64) {
        let m = self.scene.domain.min;
        (m[0], m[1], m[2])
    }

    /// Upper corner of the domain, m.
    #[getter]
    fn domain_max(&self) -> (f64, f64, f64) {
        let m = self.scene.domain.max;
        (m[0], m[1], m[2])
    }

    /// The field's shape ``(nz, ny, nx)``.
    #[getter]
    fn shape(&self) -> (usize, usize, usize) {
        let g = self.scene.domain.grid();
        (g.n[2], g.n[1], g.n[0])
    }

    /// Pickling: the document as TOML text and the source it names
    /// (``Scene.from_toml(scene.to_toml(), scene.source)`` is this scene).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let f = py.import("covsim._covsim")?.getattr("_scene_from_toml")?;
        (f, (self.to_toml(), self.source()))
            .into_pyobject(py)
            .map(|t| t.into_any())
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        match other.cast::<PyScene>() {
            Ok(o) => o.get().scene == self.scene,
            Err(_) => false,
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "Scene({:?}, agents={}, shape={:?})",
            self.scene.source.display().to_string(),
            self.scene.agents.len(),
            self.shape()
        )
    }
}

/// A scene argument: a `Scene`, or a path to a scene file.
pub fn scene_arg(v: &Bound<'_, PyAny>) -> PyResult<PyScene> {
    if let Ok(s) = v.cast::<PyScene>() {
        return Ok(s.get().clone());
    }
    let py = v.py();
    let path: PathBuf = v.extract().map_err(|_| {
        bad_arg(
            py,
            "scene",
            "expected a covsim.Scene or a path to a scene file",
        )
    })?;
    PyScene::from_file(py, path)
}

/// A scene from its pickled parts (`Scene.__reduce__`).
#[pyfunction]
pub fn _scene_from_toml(py: Python<'_>, text: &str, origin: &str) -> PyResult<PyScene> {
    PyScene::from_toml(py, text, origin)
}
