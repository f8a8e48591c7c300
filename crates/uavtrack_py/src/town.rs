//! `uavtrack._core.Town`: a town's static geometry, for plots and renderers.

use crate::errors::IntoPyResult;
use crate::gil::enter_core;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use std::sync::Arc;
use uavtrack_core::town::{ObstacleKind, RoadClass, RoadSource, Town};

#[pyclass(name = "Town", module = "uavtrack._core", frozen)]
pub struct PyTown {
    inner: Arc<Town>,
}

/// A road class as the arrays code it.
fn class_code(class: RoadClass) -> f32 {
    match class {
        RoadClass::Local => 0.0,
        RoadClass::Arterial => 1.0,
        RoadClass::Highway => 2.0,
        RoadClass::Rural => 3.0,
    }
}

fn rows<'py>(py: Python<'py>, data: Vec<f32>, cols: usize) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let n = data.len() / cols;
    PyArray1::from_vec(py, data).reshape([n, cols])
}

#[pymethods]
impl PyTown {
    #[new]
    #[pyo3(signature = (name, roads = None))]
    fn new(py: Python<'_>, name: &str, roads: Option<&str>) -> PyResult<Self> {
        let source = roads
            .map_or(Ok(RoadSource::default()), RoadSource::parse)
            .py_err(py)?;
        Ok(Self {
            inner: enter_core(py, || Town::get(name, source))?,
        })
    }

    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// Where the roads come from: "carla" or "procedural".
    #[getter]
    fn roads_source(&self) -> &'static str {
        self.inner.source().as_str()
    }

    #[getter]
    fn seen(&self) -> bool {
        Town::is_seen(&self.inner.name)
    }

    /// (min_x, min_y, max_x, max_y) in metres.
    #[getter]
    fn bounds(&self) -> (f32, f32, f32, f32) {
        let b = self.inner.bounds;
        (b[0], b[1], b[2], b[3])
    }

    /// Junction centres, float32 [N, 2]: the grid's intersections or CARLA's junctions.
    fn nodes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        rows(
            py,
            self.inner
                .junction_centres()
                .into_iter()
                .flatten()
                .collect(),
            2,
        )
    }

    /// Driving lanes' centre lines: a list of float32 [K, 2] polylines, and their road classes,
    /// float32 [L] (0 local, 1 arterial, 2 highway, 3 rural).
    #[allow(clippy::type_complexity)]
    fn lanes<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Vec<Bound<'py, PyArray2<f32>>>, Bound<'py, PyArray1<f32>>)> {
        let lines = self.inner.lane_lines();
        let classes = lines.iter().map(|(_, c)| class_code(*c)).collect();
        let paths = lines
            .into_iter()
            .map(|(points, _)| rows(py, points.into_iter().flatten().collect(), 2))
            .collect::<PyResult<_>>()?;
        Ok((paths, PyArray1::from_vec(py, classes)))
    }

    /// The procedural grid's roads, float32 [N, 8]: ax, ay, bx, by, half_width, sidewalk,
    /// lanes_per_dir, class (0 local, 1 arterial, 2 highway, 3 rural); none in CARLA's towns
    /// (see `lanes`).
    fn roads<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let t = &self.inner;
        let data = t
            .roads
            .iter()
            .flat_map(|r| {
                let (a, b) = (t.nodes[r.a], t.nodes[r.b]);
                [
                    a[0],
                    a[1],
                    b[0],
                    b[1],
                    r.half_width,
                    r.sidewalk,
                    r.lanes_per_dir as f32,
                    class_code(r.class),
                ]
            })
            .collect();
        rows(py, data, 8)
    }

    /// Buildings, float32 [N, 9]: centre xyz, half extents xyz, colour rgb (0-255).
    fn buildings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let data = self
            .inner
            .buildings
            .iter()
            .flat_map(|b| {
                [
                    b.center[0],
                    b.center[1],
                    b.center[2],
                    b.half[0],
                    b.half[1],
                    b.half[2],
                    b.color[0] as f32,
                    b.color[1] as f32,
                    b.color[2] as f32,
                ]
            })
            .collect();
        rows(py, data, 9)
    }

    /// Street furniture, float32 [N, 6]: kind (0 pole, 1 tree), x, y, height, radius, canopy radius.
    fn obstacles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let data = self
            .inner
            .obstacles
            .iter()
            .flat_map(|o| {
                let kind = if o.kind == ObstacleKind::Pole {
                    0.0
                } else {
                    1.0
                };
                [
                    kind,
                    o.position[0],
                    o.position[1],
                    o.height,
                    o.radius,
                    o.canopy,
                ]
            })
            .collect();
        rows(py, data, 6)
    }

    /// The procedural grid's zebra crossings, float32 [N, 4]: centre x, y, half extents x, y
    /// (CARLA's towns draw theirs along the walk graph's crossing links).
    fn crossings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        rows(
            py,
            self.inner
                .crossings
                .iter()
                .flat_map(|c| [c.center[0], c.center[1], c.half[0], c.half[1]])
                .collect(),
            4,
        )
    }

    /// Number of static colliders in the rapier scene (ground, buildings, trunks, canopies).
    fn collider_count(&self) -> usize {
        self.inner.scene.collider_count()
    }

    fn __repr__(&self) -> String {
        format!(
            "Town({:?}, roads={:?}, lanes={}, buildings={}, obstacles={})",
            self.inner.name,
            self.inner.source().as_str(),
            self.inner.lane_lines().len(),
            self.inner.buildings.len(),
            self.inner.obstacles.len()
        )
    }
}
