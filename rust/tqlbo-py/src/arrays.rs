// SPDX-License-Identifier: GPL-3.0-or-later
//! numpy arrays in: shape and dtype checks with clear messages, zero-copy where possible.
//!
//! The Python package normalises dtypes and contiguity before calling in (a no-op for
//! Blender's `foreach_get` buffers), so here a wrong array is an error, never a silent copy —
//! except float32 positions, which are widened to float64 once.

use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::error::MeshError;

/// `(N, 3)` positions as float64 rows: borrowed when float64, widened when float32.
pub enum Positions<'py> {
    F64(PyReadonlyArray2<'py, f64>),
    F32(Vec<[f64; 3]>),
}

impl<'py> Positions<'py> {
    pub fn extract(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Self> {
        if let Ok(a) = obj.extract::<PyReadonlyArray2<'py, f64>>() {
            check_rows(a.shape(), name)?;
            if !a.is_c_contiguous() {
                return Err(MeshError::new_err(format!("{name} must be C-contiguous")));
            }
            return Ok(Positions::F64(a));
        }
        if let Ok(a) = obj.extract::<PyReadonlyArray2<'py, f32>>() {
            check_rows(a.shape(), name)?;
            let a = a.as_array();
            let v = a.rows().into_iter().map(|r| [r[0] as f64, r[1] as f64, r[2] as f64]).collect();
            return Ok(Positions::F32(v));
        }
        Err(MeshError::new_err(format!("{name} must be a float64 or float32 array of shape (N, 3)")))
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
        return Err(MeshError::new_err(format!("{name} must have shape (N, 3), got {shape:?}")));
    }
    Ok(())
}

/// A contiguous 1-D int32 array.
pub fn indices<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<PyReadonlyArray1<'py, i32>> {
    let a = obj.extract::<PyReadonlyArray1<'py, i32>>().map_err(|_| MeshError::new_err(format!("{name} must be a 1-D int32 array")))?;
    if !a.is_c_contiguous() {
        return Err(MeshError::new_err(format!("{name} must be contiguous")));
    }
    Ok(a)
}

/// A contiguous 1-D float64 array of length `n`.
pub fn scalars<'py>(obj: &Bound<'py, PyAny>, name: &str, n: usize) -> PyResult<PyReadonlyArray1<'py, f64>> {
    let a = obj
        .extract::<PyReadonlyArray1<'py, f64>>()
        .map_err(|_| pyo3::exceptions::PyValueError::new_err(format!("{name} must be a 1-D float64 array")))?;
    if a.len() != n {
        return Err(pyo3::exceptions::PyValueError::new_err(format!("{name} has {} entries, expected {n}", a.len())));
    }
    if !a.is_c_contiguous() {
        return Err(pyo3::exceptions::PyValueError::new_err(format!("{name} must be contiguous")));
    }
    Ok(a)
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
}
