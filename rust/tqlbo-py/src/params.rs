// SPDX-License-Identifier: GPL-3.0-or-later
//! Keyword options, the one rule for reading a parameter, and the progress-callback contract.
//!
//! # Options: declared once
//!
//! Each tool's keyword options are one [`options!`] struct (field, type, default), e.g.
//! `smooth::SmoothOptions`. The public callables take them as `**options`
//! (`smooth(positions, corner_verts, face_offsets, *, weights=None, progress=None, **options)`)
//! and [`parse`] fills the struct from that dict: a missing keyword keeps its default, an
//! unknown one is a `TypeError` listing the accepted names, and each value is read by the rule
//! of its type below, with a message naming it. So a tool's options are written once — not in
//! a pyo3 signature, a Rust parameter list and a call per entry point (the skeleton had its 14
//! options three times in Rust and again in Python) — and `smooth` and `Smoother.smooth` share
//! them. `tqlbo/_native.pyi` spells the keywords out for type checkers and IDEs;
//! `tests/test_api.py` checks it against [`defaults`] (exported as `_native._OPTIONS`) and
//! against the module (mypy's stubtest).
//!
//! Only arrays (`weights`, `guess`) and `progress` are named in the pyo3 signatures: they are
//! inputs, not settings. Everything a tool needs to run at all (the mesh arrays, anchor
//! weights, anchor targets, the brush centre and radius) is positional; everything else is
//! keyword-only.
//!
//! # One rule for parameter values
//!
//! | parameter type | accepted                                          | `TypeError`            | `tqlbo.ParameterError` (a `ValueError`)        |
//! |----------------|---------------------------------------------------|------------------------|-----------------------------------------------|
//! | number         | int, float, numpy scalars (anything `float()` takes except str) | None, str, sequences | an int too large for a float               |
//! | count          | int, numpy integer, a float with an integral value | None, str, bool       | negative, fractional (2.7), NaN, > 2⁶⁴ − 1     |
//! | flag           | bool, numpy.bool_, 0 or 1                          | anything else         |                                               |
//! | choice         | str                                               | anything else         | an unknown name (the core's message)          |
//! | `progress`     | None or a callable                                | anything else         |                                               |
//!
//! Range checks (λ at most 1e5, `iterations` at most 10 000, …) are the core's, which names
//! the parameter too. Nothing is truncated or wrapped silently, and no `OverflowError` leaks.
//!
//! # Progress callbacks
//!
//! `progress(info)` is called with one dict between steps: `"tool"` (str), `"done"` and
//! `"total"` (int: steps finished, and their number — an upper bound where a tool may stop
//! early, as the skeleton does at its volume ratio), `"fraction"` (float in [0, 1], the best
//! estimate of the share of work done: what a progress bar shows), then the tool's own keys.
//! Returning `False` (the bool, or `numpy.False_`) cancels with `tqlbo.Cancelled`; any other
//! value (None, True, 0, "") continues. An exception raised by the callback stops the core at that step and
//! propagates unchanged. A non-callable `progress` is a `TypeError` before any work starts.
//!
//! The same hook checks for pending signals (`Python::check_signals`, in the main thread), so
//! Ctrl-C raises `KeyboardInterrupt` between iterations of a long call even without a callback
//! — at most every [`SIGNAL_INTERVAL`] then, so a busy Python thread elsewhere does not make
//! each iteration wait for the GIL.

use std::time::{Duration, Instant};

use pyo3::exceptions::{PyOverflowError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyString};

use crate::error::ParameterError;

/// A tool's keyword options (made by [`options!`]).
pub trait Options: Default {
    /// The keyword names, in declaration order.
    fn names() -> Vec<&'static str>;
    /// Sets option `key` from `value`; `Ok(false)` when `key` is not one of these options.
    fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<bool>;
    /// Adds `{name: default}` of every option to `out`.
    fn add_defaults(out: &Bound<'_, PyDict>) -> PyResult<()>;
}

/// Two option sets read from one `**options` dict (e.g. the operator kind plus the smoothing
/// options of the one-shot `smooth`).
impl<A: Options, B: Options> Options for (A, B) {
    fn names() -> Vec<&'static str> {
        let mut n = A::names();
        n.extend(B::names());
        n
    }
    fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<bool> {
        Ok(self.0.set(key, value)? || self.1.set(key, value)?)
    }
    fn add_defaults(out: &Bound<'_, PyDict>) -> PyResult<()> {
        A::add_defaults(out)?;
        B::add_defaults(out)
    }
}

/// Declares a tool's keyword options once: the struct, its defaults, and how each field is
/// read from the keyword arguments (by the [`Param`] rule of its type).
macro_rules! options {
    (
        $(#[$attr:meta])*
        pub struct $name:ident {
            $( $(#[$fattr:meta])* $field:ident : $ty:ty = $default:expr ),* $(,)?
        }
    ) => {
        $(#[$attr])*
        #[derive(Debug, Clone, PartialEq)]
        pub struct $name {
            $( $(#[$fattr])* pub $field: $ty, )*
        }

        impl Default for $name {
            fn default() -> Self {
                $name { $( $field: $default, )* }
            }
        }

        impl $crate::params::Options for $name {
            fn names() -> Vec<&'static str> {
                vec![$( stringify!($field) ),*]
            }
            fn set(&mut self, key: &str, value: &::pyo3::Bound<'_, ::pyo3::PyAny>) -> ::pyo3::PyResult<bool> {
                match key {
                    $( stringify!($field) => self.$field = $crate::params::Param::read(value, stringify!($field))?, )*
                    _ => return Ok(false),
                }
                Ok(true)
            }
            fn add_defaults(out: &::pyo3::Bound<'_, ::pyo3::types::PyDict>) -> ::pyo3::PyResult<()> {
                use ::pyo3::types::PyDictMethods;
                let d = <$name as Default>::default();
                $( out.set_item(stringify!($field), d.$field)?; )*
                Ok(())
            }
        }
    };
}
pub(crate) use options;

/// Reads `O` from the `**options` of a call to `function` (for the messages).
pub fn parse<O: Options>(function: &str, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<O> {
    let mut o = O::default();
    if let Some(kw) = kwargs {
        for (k, v) in kw.iter() {
            let key = k.cast::<PyString>()?.to_cow()?;
            if !o.set(&key, &v)? {
                return Err(PyTypeError::new_err(format!(
                    "{function}() got an unexpected keyword argument '{key}' (its options are: {})",
                    O::names().join(", ")
                )));
            }
        }
    }
    Ok(o)
}

/// `{name: default}` of `O`, for `_native._OPTIONS`.
pub fn defaults<'py, O: Options>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    O::add_defaults(&d)?;
    Ok(d)
}

/// How a parameter of this type is read from Python (the table in the module docs).
pub trait Param: Sized {
    fn read(v: &Bound<'_, PyAny>, name: &str) -> PyResult<Self>;
}

impl Param for f64 {
    fn read(v: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
        number(v, name)
    }
}

impl Param for usize {
    fn read(v: &Bound<'_, PyAny>, name: &str) -> PyResult<usize> {
        count(v, name)
    }
}

impl Param for bool {
    fn read(v: &Bound<'_, PyAny>, name: &str) -> PyResult<bool> {
        flag(v, name)
    }
}

impl Param for String {
    fn read(v: &Bound<'_, PyAny>, name: &str) -> PyResult<String> {
        v.extract::<String>().map_err(|_| PyTypeError::new_err(format!("{name} must be a string, got {}", describe(v))))
    }
}

impl<T: Param> Param for Option<T> {
    fn read(v: &Bound<'_, PyAny>, name: &str) -> PyResult<Option<T>> {
        if v.is_none() {
            Ok(None)
        } else {
            T::read(v, name).map(Some)
        }
    }
}

/// A `(centroid, volume)` pair (smoothing's `volume_reference`).
impl Param for ([f64; 3], f64) {
    fn read(v: &Bound<'_, PyAny>, name: &str) -> PyResult<([f64; 3], f64)> {
        let shape = || PyTypeError::new_err(format!("{name} must be a (centroid, volume) pair, got {}", describe(v)));
        let (c, vol): (Bound<'_, PyAny>, Bound<'_, PyAny>) = v.extract().map_err(|_| shape())?;
        let c: Vec<Bound<'_, PyAny>> = c.extract().map_err(|_| shape())?;
        if c.len() != 3 {
            return Err(shape());
        }
        let mut centroid = [0.0; 3];
        for (k, x) in c.iter().enumerate() {
            centroid[k] = number(x, &format!("{name} centroid[{k}]"))?;
        }
        Ok((centroid, number(&vol, &format!("{name} volume"))?))
    }
}

/// A short description of a value for messages: `None`, `'abc' (str)`, `[1, 2] (list)`.
pub fn describe(v: &Bound<'_, PyAny>) -> String {
    if v.is_none() {
        return "None".into();
    }
    let mut r = v.repr().map(|r| r.to_string()).unwrap_or_else(|_| "?".into());
    if r.chars().count() > 60 {
        r = r.chars().take(57).collect::<String>() + "...";
    }
    let ty = v.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
    format!("{r} ({ty})")
}

/// A real number: anything `float()` accepts except strings.
pub fn number(v: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    if v.is_instance_of::<PyString>() {
        return Err(PyTypeError::new_err(format!("{name} must be a number, got {}", describe(v))));
    }
    match v.extract::<f64>() {
        Ok(x) => Ok(x),
        Err(e) if e.is_instance_of::<PyOverflowError>(v.py()) => {
            Err(ParameterError::new_err(format!("{name} = {} is too large for a float", describe(v))))
        }
        Err(_) => Err(PyTypeError::new_err(format!("{name} must be a number, got {}", describe(v)))),
    }
}

/// A non-negative whole number: an int (or numpy integer), or a float with an integral value.
pub fn count(v: &Bound<'_, PyAny>, name: &str) -> PyResult<usize> {
    let bad_type = || PyTypeError::new_err(format!("{name} must be a whole number, got {}", describe(v)));
    if v.is_instance_of::<PyBool>() || v.is_none() || v.is_instance_of::<PyString>() {
        return Err(bad_type());
    }
    let negative = || ParameterError::new_err(format!("{name} must be ≥ 0, got {}", describe(v)));
    let too_large = || ParameterError::new_err(format!("{name} = {} is too large", describe(v)));
    if !v.hasattr("__index__")? {
        // A float (or a numpy float, a Fraction): only integral values, no truncation.
        let x = v.extract::<f64>().map_err(|_| bad_type())?;
        if x.is_nan() || x.fract() != 0.0 {
            return Err(ParameterError::new_err(format!("{name} must be a whole number, got {}", describe(v))));
        }
        if x < 0.0 {
            return Err(negative());
        }
        if x >= u64::MAX as f64 {
            return Err(too_large());
        }
        return Ok(x as usize);
    }
    match v.extract::<u64>() {
        Ok(n) => usize::try_from(n).map_err(|_| too_large()),
        Err(e) if e.is_instance_of::<PyOverflowError>(v.py()) => {
            if v.lt(0)? {
                Err(negative())
            } else {
                Err(too_large())
            }
        }
        Err(_) => Err(bad_type()),
    }
}

/// True or False: a bool, a numpy.bool_, or the integers 0 and 1.
pub fn flag(v: &Bound<'_, PyAny>, name: &str) -> PyResult<bool> {
    if let Ok(b) = v.extract::<bool>() {
        return Ok(b);
    }
    if !v.is_instance_of::<PyFloat>() {
        if let Ok(i) = v.extract::<i64>() {
            if i == 0 || i == 1 {
                return Ok(i == 1);
            }
        }
    }
    Err(PyTypeError::new_err(format!("{name} must be True or False, got {}", describe(v))))
}

/// `progress`: None or a callable, checked before any work starts.
pub fn callback(v: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Py<PyAny>>> {
    match v {
        None => Ok(None),
        Some(v) if v.is_none() => Ok(None),
        Some(v) if v.is_callable() => Ok(Some(v.clone().unbind())),
        Some(v) => Err(PyTypeError::new_err(format!("progress must be callable or None, got {}", describe(v)))),
    }
}

/// Without a callback, pending signals are checked at most this often.
pub const SIGNAL_INTERVAL: Duration = Duration::from_millis(50);

/// The progress hook a core call gets (see the module docs): calls the callback and checks
/// for signals, from inside the GIL-free core work.
pub struct Reporter {
    tool: &'static str,
    callback: Option<Py<PyAny>>,
    /// Only the main thread receives signals; elsewhere nothing is checked without a callback.
    signals: bool,
    last_check: Instant,
    /// The callback's (or a signal handler's) exception: it replaces the core's `Cancelled`.
    error: Option<PyErr>,
}

impl Reporter {
    /// A reporter for `tool`, created with the GIL held (it asks whether this is the main thread).
    pub fn new(py: Python<'_>, tool: &'static str, callback: Option<Py<PyAny>>) -> Reporter {
        let signals = is_main_thread(py);
        Reporter { tool, callback, signals, last_check: Instant::now(), error: None }
    }

    /// One report: `false` stops the core (the callback returned `False` or raised, or a
    /// signal handler raised). `extra` adds the tool's own keys to the dict.
    pub fn report(&mut self, done: usize, total: usize, fraction: f64, extra: impl FnOnce(&Bound<'_, PyDict>) -> PyResult<()>) -> bool {
        if self.callback.is_none() && !(self.signals && self.last_check.elapsed() >= SIGNAL_INTERVAL) {
            return true;
        }
        self.last_check = Instant::now();
        Python::attach(|py| {
            let outcome = (|| -> PyResult<bool> {
                if self.signals {
                    py.check_signals()?;
                }
                let Some(cb) = &self.callback else { return Ok(true) };
                let info = info_dict(py, self.tool, done, total, fraction, extra)?;
                let answer = cb.bind(py).call1((info,))?;
                // `False` (or numpy's False) cancels; pyo3's bool extraction takes nothing else.
                Ok(!matches!(answer.extract::<bool>(), Ok(false)))
            })();
            outcome.unwrap_or_else(|e| {
                self.error = Some(e);
                false
            })
        })
    }

    /// The call's result: the callback's or a signal's exception first, else the core's.
    pub fn finish<T>(self, result: PyResult<T>) -> PyResult<T> {
        match self.error {
            Some(e) => Err(e),
            None => result,
        }
    }
}

/// The progress dict: the common keys, then the tool's own.
pub fn info_dict<'py>(
    py: Python<'py>,
    tool: &str,
    done: usize,
    total: usize,
    fraction: f64,
    extra: impl FnOnce(&Bound<'py, PyDict>) -> PyResult<()>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("tool", tool)?;
    d.set_item("done", done)?;
    d.set_item("total", total)?;
    d.set_item("fraction", fraction.clamp(0.0, 1.0))?;
    extra(&d)?;
    Ok(d)
}

fn is_main_thread(py: Python<'_>) -> bool {
    (|| -> PyResult<bool> {
        let threading = py.import("threading")?;
        Ok(threading.call_method0("current_thread")?.is(&threading.call_method0("main_thread")?))
    })()
    .unwrap_or(false)
}
