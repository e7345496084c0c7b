//! Conversions at the boundary: Python values to TOML values (for scene
//! overrides), TOML and JSON values to Python objects, and covsim's
//! [`Error`] to Python exceptions.
//!
//! Bad input ([`Error::Input`], [`Error::Argument`]) becomes an
//! `InputError`, a subclass of `ValueError` whose message is the one
//! `covsim` prints after `error: ` before exiting with status 2
//! (`FILE: KEY: what is wrong`), with the parts as attributes `file`, `key`
//! and `msg`.

use covsim::Error;
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

pyo3::create_exception!(
    covsim,
    InputError,
    PyValueError,
    "Bad input (a scene, a key, an argument): the message is covsim's exit-2 message, \
     `FILE: KEY: what is wrong`; the attributes `file`, `key` and `msg` hold its parts."
);
pyo3::create_exception!(
    covsim,
    GpuError,
    PyRuntimeError,
    "No usable GPU adapter, or the GPU failed."
);
pyo3::create_exception!(
    covsim,
    SimulationError,
    PyRuntimeError,
    "The simulation cannot go on (a non-finite number, a misuse of the step phases)."
);

/// covsim's error as the Python exception of its kind.
pub fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let text = e.to_string();
    match e {
        Error::Input { file, key, msg } => {
            let err = InputError::new_err(text);
            let v = err.value(py);
            // Attributes are a convenience: failing to set one changes nothing else.
            let _ = v.setattr("file", file.display().to_string());
            let _ = v.setattr("key", key);
            let _ = v.setattr("msg", msg);
            err
        }
        Error::Argument { arg, msg } => {
            let err = InputError::new_err(text);
            let v = err.value(py);
            let _ = v.setattr("file", py.None());
            let _ = v.setattr("key", arg);
            let _ = v.setattr("msg", msg);
            err
        }
        // A run directory another live run writes (exit 2 in the CLI).
        Error::Locked { dir, holder } => {
            let err = InputError::new_err(text);
            let v = err.value(py);
            let _ = v.setattr("file", dir.display().to_string());
            let _ = v.setattr("key", "-");
            let _ = v.setattr("msg", format!("locked by {holder}"));
            err
        }
        Error::Io { .. } => PyOSError::new_err(text),
        Error::Gpu(_) | Error::GpuApi { .. } => GpuError::new_err(text),
        Error::NonFinite { .. }
        | Error::Other(_)
        | Error::Thread { .. }
        | Error::ThreadPool(_)
        | Error::Json(_)
        | Error::TomlWrite(_) => SimulationError::new_err(text),
    }
}

/// An `InputError` for argument `arg` of a Python call.
pub fn bad_arg(py: Python<'_>, arg: &str, msg: impl Into<String>) -> PyErr {
    to_py(
        py,
        Error::Argument {
            arg: arg.into(),
            msg: msg.into(),
        },
    )
}

/// A Python value as a TOML value: bool, int, float, str, sequences (lists,
/// tuples, numpy arrays) and mappings; numpy scalars through `.item()`.
/// `None` is refused here (the caller gives it its meaning). `key` names the
/// value in errors.
pub fn to_toml(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    let py = v.py();
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return match v.extract::<i64>() {
            Ok(i) => Ok(toml::Value::Integer(i)),
            Err(_) => Err(bad_arg(py, key, "integer out of the 64-bit range")),
        };
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| bad_arg(py, key, "table keys must be strings"))?;
            let sub = format!("{key}.{k}");
            if x.is_none() {
                return Err(bad_arg(py, &sub, "None is not a TOML value"));
            }
            t.insert(k, to_toml(&sub, &x)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut a = Vec::new();
        for (i, x) in v.try_iter()?.enumerate() {
            let x = x?;
            let sub = format!("{key}.{}", i + 1);
            if x.is_none() {
                return Err(bad_arg(py, &sub, "None is not a TOML value"));
            }
            a.push(to_toml(&sub, &x)?);
        }
        return Ok(toml::Value::Array(a));
    }
    // numpy arrays and scalars: their plain Python form.
    if v.hasattr("tolist")? {
        let plain = v.call_method0("tolist")?;
        if !plain.is(v) {
            return to_toml(key, &plain);
        }
    }
    Err(PyTypeError::new_err(format!(
        "{key}: cannot write a {} as a TOML value",
        v.get_type().name()?
    )))
}

/// A TOML value as a Python object.
pub fn toml_to_py<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(toml_to_py(py, x)?)?;
            }
            l.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, toml_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A JSON value as a Python object (`null` → `None`).
pub fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value as J;
    Ok(match v {
        J::Null => py.None().into_bound(py),
        J::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        J::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.into_pyobject(py)?.into_any()
            } else if let Some(u) = n.as_u64() {
                u.into_pyobject(py)?.into_any()
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any()
            }
        }
        J::String(s) => s.into_pyobject(py)?.into_any(),
        J::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any()
        }
        J::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}
