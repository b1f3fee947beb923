// SPDX-License-Identifier: GPL-3.0-or-later
//! numpy arrays in: shape and dtype checks with clear messages, zero-copy where possible.
//!
//! Fast path: Blender's `foreach_get` buffers and other C-contiguous arrays of the right dtype
//! (float64 positions, int32 indices, float64 weights) are borrowed in place; float32
//! positions are widened once. Anything else is converted once through numpy
//! (`numpy.asarray` / `ascontiguousarray`: lists, other integer dtypes after a range check,
//! non-contiguous arrays) or refused with a message naming the array. Unusable mesh arrays
//! raise `tqlbo.MeshError`, unusable per-vertex parameters (`weights`, `center`)
//! `tqlbo.ParameterError`.

use numpy::{PyArrayDescrMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::error::{run, to_py, MeshError, ParameterError};

/// `numpy.asarray(obj)` (or `numpy.ascontiguousarray(obj, dtype)`), its errors named.
fn convert<'py>(
    obj: &Bound<'py, PyAny>,
    dtype: Option<&str>,
    name: &str,
    err: fn(String) -> PyErr,
) -> PyResult<Bound<'py, PyUntypedArray>> {
    let np = obj.py().import("numpy")?;
    let a = match dtype {
        None => np.call_method1("asarray", (obj,)),
        Some(dt) => np.call_method1("ascontiguousarray", (obj, dt)),
    };
    let a = a.map_err(|e| err(format!("{name} must be a numeric array: {}", e.value(obj.py()))))?;
    a.cast_into::<PyUntypedArray>().map_err(|_| err(format!("{name} must be a numeric array")))
}

fn mesh_err(m: String) -> PyErr {
    MeshError::new_err(m)
}

fn param_err(m: String) -> PyErr {
    ParameterError::new_err(m)
}

/// `(N, 3)` positions as float64 rows: borrowed when float64, widened when float32.
pub enum Positions<'py> {
    F64(PyReadonlyArray2<'py, f64>),
    F32(Vec<[f64; 3]>),
}

impl<'py> Positions<'py> {
    pub fn extract(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Self> {
        if let Ok(a) = obj.extract::<PyReadonlyArray2<'py, f64>>() {
            if a.is_c_contiguous() {
                check_rows(a.shape(), name)?;
                return Ok(Positions::F64(a));
            }
        }
        if let Ok(a) = obj.extract::<PyReadonlyArray2<'py, f32>>() {
            check_rows(a.shape(), name)?;
            let a = a.as_array();
            let what = format!("{name} widened to float64");
            let v =
                tqlbo::util::try_collect(a.rows().into_iter().map(|r| [r[0] as f64, r[1] as f64, r[2] as f64]), &what).map_err(to_py)?;
            return Ok(Positions::F32(v));
        }
        // Other dtypes, lists, non-contiguous float64: one conversion.
        let a = convert(obj, None, name, mesh_err)?;
        let kind = a.dtype().kind();
        if !matches!(kind, b'f' | b'i' | b'u') {
            return Err(MeshError::new_err(format!("{name} must be a numeric (N, 3) array, got dtype {}", a.dtype())));
        }
        check_rows(a.shape(), name)?;
        let a = convert(a.as_any(), Some("float64"), name, mesh_err)?;
        Ok(Positions::F64(a.extract::<PyReadonlyArray2<'py, f64>>()?))
    }

    pub fn as_rows(&self) -> &[[f64; 3]] {
        match self {
            Positions::F64(a) => bytemuck::cast_slice(a.as_slice().expect("checked contiguous")),
            Positions::F32(v) => v,
        }
    }
}

fn check_rows(shape: &[usize], name: &str) -> PyResult<()> {
    if shape.len() != 2 || shape[1] != 3 {
        return Err(MeshError::new_err(format!("{name} must have shape (N, 3), got {}", shape_str(shape))));
    }
    Ok(())
}

fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// A contiguous 1-D int32 array; other integer dtypes are converted after a range check.
pub fn indices<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<PyReadonlyArray1<'py, i32>> {
    if let Ok(a) = obj.extract::<PyReadonlyArray1<'py, i32>>() {
        if a.is_c_contiguous() {
            return Ok(a);
        }
    }
    let a = convert(obj, None, name, mesh_err)?;
    if a.ndim() != 1 {
        return Err(MeshError::new_err(format!("{name} must be 1-D, got shape {}", shape_str(a.shape()))));
    }
    let kind = a.dtype().kind();
    if !matches!(kind, b'i' | b'u') {
        if a.len() != 0 {
            return Err(MeshError::new_err(format!("{name} must hold integers, got dtype {}", a.dtype())));
        }
    } else if a.len() != 0 {
        let (lo, hi): (i128, i128) = (a.call_method0("min")?.extract()?, a.call_method0("max")?.extract()?);
        if lo < i32::MIN as i128 || hi > i32::MAX as i128 {
            return Err(MeshError::new_err(format!("{name} has values outside the int32 range")));
        }
    }
    let a = convert(a.as_any(), Some("int32"), name, mesh_err)?;
    a.extract::<PyReadonlyArray1<'py, i32>>()
}

/// A contiguous 1-D float64 array of `n` values (one per vertex).
pub fn scalars<'py>(obj: &Bound<'py, PyAny>, name: &str, n: usize) -> PyResult<PyReadonlyArray1<'py, f64>> {
    let a = match obj.extract::<PyReadonlyArray1<'py, f64>>() {
        Ok(a) if a.is_c_contiguous() => a,
        _ => {
            let a = convert(obj, Some("float64"), name, param_err)?;
            if a.ndim() != 1 {
                return Err(ParameterError::new_err(format!(
                    "{name} must be 1-D (one value per vertex), got shape {}",
                    shape_str(a.shape())
                )));
            }
            a.extract::<PyReadonlyArray1<'py, f64>>()?
        }
    };
    if a.len() != n {
        return Err(ParameterError::new_err(format!("{name} has {} entries, expected {n} (one per vertex)", a.len())));
    }
    Ok(a)
}

/// A contiguous 1-D bool array of `n` values (one per vertex), borrowed when it is one; lists
/// and non-contiguous arrays are converted, other dtypes refused (no silent `!= 0`).
pub fn flags<'py>(obj: &Bound<'py, PyAny>, name: &str, n: usize) -> PyResult<PyReadonlyArray1<'py, bool>> {
    let a = match obj.extract::<PyReadonlyArray1<'py, bool>>() {
        Ok(a) if a.is_c_contiguous() => a,
        _ => {
            let a = convert(obj, None, name, param_err)?;
            if a.ndim() != 1 || a.dtype().kind() != b'b' {
                return Err(ParameterError::new_err(format!(
                    "{name} must be a 1-D bool array (one value per vertex), got shape {} and dtype {}",
                    shape_str(a.shape()),
                    a.dtype()
                )));
            }
            convert(a.as_any(), Some("bool"), name, param_err)?.extract::<PyReadonlyArray1<'py, bool>>()?
        }
    };
    if a.len() != n {
        return Err(ParameterError::new_err(format!("{name} has {} entries, expected {n} (one per vertex)", a.len())));
    }
    Ok(a)
}

/// The brush centre(s): shape `(3,)` or `(m, 3)`, see [`param_points`].
pub fn centers(obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; 3]>> {
    param_points(obj, "center", true)
}

/// A small array of points given as a parameter (brush centres, bone heads and tails):
/// shape `(m, 3)` (or `(3,)` for one point when `single`), float64 used in place, anything
/// else converted once; `tqlbo.ParameterError` naming `name` otherwise.
pub fn param_points(obj: &Bound<'_, PyAny>, name: &str, single: bool) -> PyResult<Vec<[f64; 3]>> {
    // Fast path (a dab per mouse event): a float64 array of shape (m, 3) or (3,).
    if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f64>>() {
        if a.shape()[1] == 3 {
            return tqlbo::util::try_collect(a.as_array().rows().into_iter().map(|r| [r[0], r[1], r[2]]), name).map_err(to_py);
        }
    } else if let Ok(a) = obj.extract::<PyReadonlyArray1<'_, f64>>() {
        if single && a.len() == 3 {
            let a = a.as_array();
            return Ok(vec![[a[0], a[1], a[2]]]);
        }
    }
    let a = convert(obj, Some("float64"), name, param_err)?;
    let shape = a.shape().to_vec();
    let ok = matches!(shape.as_slice(), [_, 3]) || (single && matches!(shape.as_slice(), [3]));
    if !ok {
        let want = if single { "(3,) or (m, 3)" } else { "(m, 3)" };
        return Err(ParameterError::new_err(format!("{name} must have shape {want}, got {}", shape_str(&shape))));
    }
    let flat: Vec<f64> = a.call_method0("ravel")?.extract()?;
    Ok(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// Positions and validated connectivity, borrowed from the caller's arrays.
pub struct MeshArgs<'py> {
    pub positions: Positions<'py>,
    pub corner_verts: PyReadonlyArray1<'py, i32>,
    pub face_offsets: PyReadonlyArray1<'py, i32>,
}

impl<'py> MeshArgs<'py> {
    pub fn extract(positions: &Bound<'py, PyAny>, corner_verts: &Bound<'py, PyAny>, face_offsets: &Bound<'py, PyAny>) -> PyResult<Self> {
        Ok(MeshArgs {
            positions: Positions::extract(positions, "positions")?,
            corner_verts: indices(corner_verts, "corner_verts")?,
            face_offsets: indices(face_offsets, "face_offsets")?,
        })
    }

    /// Borrowed views for the core: (positions, corner_verts, face_offsets).
    pub fn views(&self) -> (&[[f64; 3]], &[i32], &[i32]) {
        (
            self.positions.as_rows(),
            self.corner_verts.as_slice().expect("checked contiguous"),
            self.face_offsets.as_slice().expect("checked contiguous"),
        )
    }

    /// Validates the connectivity into a core [`tqlbo::Mesh`] (with
    /// [`tqlbo::mesh::check_geometry`] on the positions too when `check_geometry`) and runs `f`
    /// on the mesh and the positions — all with the GIL released, errors mapped as by
    /// [`run`]. The one way a binding builds a mesh from the three arrays.
    pub fn with_mesh<'a, T, F>(&'a self, py: Python<'_>, check_geometry: bool, f: F) -> PyResult<T>
    where
        F: FnOnce(tqlbo::Mesh<'a>, &'a [[f64; 3]]) -> tqlbo::Result<T> + Send,
        T: Send,
    {
        let (p, cv, fo) = self.views();
        run(py, || {
            let mesh = tqlbo::Mesh::new(p.len(), cv, fo)?;
            if check_geometry {
                tqlbo::mesh::check_geometry(&mesh, p)?;
            }
            f(mesh, p)
        })
    }
}

/// [`MeshArgs::extract`] then [`MeshArgs::with_mesh`]: the constructors' mesh, from the three
/// arrays to the core object built on it (`positions` only borrowed while `f` runs).
pub fn on_mesh<'py, T, F>(py: Python<'py>, arrays: [&Bound<'py, PyAny>; 3], check_geometry: bool, f: F) -> PyResult<T>
where
    F: for<'a> FnOnce(tqlbo::Mesh<'a>, &'a [[f64; 3]]) -> tqlbo::Result<T> + Send,
    T: Send,
{
    let [positions, corner_verts, face_offsets] = arrays;
    MeshArgs::extract(positions, corner_verts, face_offsets)?.with_mesh(py, check_geometry, f)
}

/// `(n, 3)` float64 numpy array from rows (one copy, into numpy's buffer).
pub fn points<'py>(py: Python<'py>, rows: &[[f64; 3]]) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let flat: &[f64] = bytemuck::cast_slice(rows);
    numpy::ndarray::ArrayView2::from_shape((rows.len(), 3), flat)
        .map(|v| numpy::PyArray2::from_array(py, &v))
        .map_err(|e| crate::error::InternalError::new_err(e.to_string()))
}
