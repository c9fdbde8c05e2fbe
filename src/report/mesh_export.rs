//! The cortex map as a 3-D mesh with per-vertex values (legacy VTK PolyData and binary
//! PLY), for 3D Slicer, ParaView and MeshLab.
//!
//! Each vertex carries the values of the nearest entry point within
//! [`PATCH_RADIUS_MM`] (the rule Fig. 7 colours by), copied exactly, never
//! interpolated; a vertex with no entry that near has `entry_id` −1, `status` 0 and NaN
//! for every other value. Coordinates are world mm, RAS (D1); the VTK header says
//! `SPACE=RAS`, which 3D Slicer reads as the file's coordinate system.

use glam::{DVec3, Vec3};

use crate::error::Result;
use crate::render::Mesh;
use crate::sweep::results::{EntryRow, ResultsFile};

/// A vertex takes the values of the nearest entry within this distance (mm).
pub const PATCH_RADIUS_MM: f32 = 4.0;

/// One named per-vertex array.
#[derive(Clone, Debug, PartialEq)]
pub struct VertexArray {
    pub name: String,
    pub values: Vec<f32>,
}

/// The cortex surface and its per-vertex arrays.
#[derive(Clone, Debug)]
pub struct CortexMap {
    pub positions: Vec<Vec3>,
    /// Three indices per triangle.
    pub triangles: Vec<u32>,
    pub arrays: Vec<VertexArray>,
}

/// The status code of an entry, as in `map_feasible.nii.gz`: 3 straight path feasible,
/// 2 only a curved path, 1 no path.
pub fn status_code(r: &EntryRow) -> f32 {
    if r.line_feasible {
        3.0
    } else if r.feasible() {
        2.0
    } else {
        1.0
    }
}

/// The cortex map of a sweep: `entry_id`, `status`, `cost`, `min_dist_<class>_mm`,
/// `placement_tolerance_mm`, `sulcal_depth_mm` per vertex (see the module comment).
pub fn cortex_map(cortex: &Mesh, res: &ResultsFile) -> Result<CortexMap> {
    let pts: Vec<Vec3> = res
        .entries
        .iter()
        .map(|r| DVec3::from_array(r.position).as_vec3())
        .collect();
    let near = crate::render::figures::nearest_entries(&cortex.positions, &pts, PATCH_RADIUS_MM)?;
    let of = |f: &dyn Fn(&EntryRow) -> Option<f64>| -> Vec<f32> {
        near.iter()
            .map(|n| {
                n.and_then(|i| f(&res.entries[i]))
                    .map_or(f32::NAN, |v| v as f32)
            })
            .collect()
    };
    let mut arrays = vec![
        VertexArray {
            name: "entry_id".into(),
            values: near
                .iter()
                .map(|n| n.map_or(-1.0, |i| res.entries[i].id as f32))
                .collect(),
        },
        VertexArray {
            name: "status".into(),
            values: near
                .iter()
                .map(|n| n.map_or(0.0, |i| status_code(&res.entries[i])))
                .collect(),
        },
        VertexArray {
            name: "cost".into(),
            values: of(&|r| r.cost),
        },
    ];
    for (c, name) in res.obstacle_classes.iter().enumerate() {
        arrays.push(VertexArray {
            name: format!("min_dist_{name}_mm"),
            values: of(&|r| r.min_dist_mm.get(c).copied().flatten()),
        });
    }
    arrays.push(VertexArray {
        name: "placement_tolerance_mm".into(),
        values: of(&|r| r.placement_tolerance_mm),
    });
    arrays.push(VertexArray {
        name: "sulcal_depth_mm".into(),
        values: of(&|r| Some(r.sulcal_depth_mm)),
    });
    Ok(CortexMap {
        positions: cortex.positions.clone(),
        triangles: cortex.indices.clone(),
        arrays,
    })
}

/// A coarse copy of a mesh for the report's 3-D view: vertices clustered on a grid of
/// `cell_mm` (each cluster at its mean), triangles that collapse dropped. The cell
/// doubles until fewer than 65 536 vertices remain (16-bit indices in WebGL).
pub fn decimate(mesh: &Mesh, cell_mm: f32) -> (Vec<[f32; 3]>, Vec<u16>) {
    let mut cell = cell_mm.max(0.1);
    loop {
        let mut index: std::collections::HashMap<[i32; 3], u32> = std::collections::HashMap::new();
        let mut sums: Vec<(Vec3, u32)> = Vec::new();
        let remap: Vec<u32> = mesh
            .positions
            .iter()
            .map(|p| {
                let k = (*p / cell).floor().as_ivec3().to_array();
                let i = *index.entry(k).or_insert_with(|| {
                    sums.push((Vec3::ZERO, 0));
                    (sums.len() - 1) as u32
                });
                sums[i as usize].0 += *p;
                sums[i as usize].1 += 1;
                i
            })
            .collect();
        if sums.len() >= 65_536 {
            cell *= 2.0;
            continue;
        }
        let pos = sums
            .iter()
            .map(|(s, n)| (*s / *n as f32).to_array())
            .collect();
        let mut tris = Vec::new();
        for t in mesh.indices.chunks_exact(3) {
            let [a, b, c] = [
                remap[t[0] as usize],
                remap[t[1] as usize],
                remap[t[2] as usize],
            ];
            if a != b && b != c && a != c {
                tris.extend([a as u16, b as u16, c as u16]);
            }
        }
        return (pos, tris);
    }
}

/// Legacy VTK (version 4.2, binary, big-endian) PolyData: points, triangles and one
/// `SCALARS` array per vertex array.
pub fn to_vtk(map: &CortexMap, title: &str) -> Vec<u8> {
    let n = map.positions.len();
    let t = map.triangles.len() / 3;
    let mut out = Vec::with_capacity(n * 12 * (1 + map.arrays.len()) + t * 16 + 1024);
    // The title line must be one line of at most 255 characters.
    let title: String = title
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .take(200)
        .collect();
    out.extend_from_slice(
        format!("# vtk DataFile Version 4.2\n{title} SPACE=RAS\nBINARY\nDATASET POLYDATA\n")
            .as_bytes(),
    );
    out.extend_from_slice(format!("POINTS {n} float\n").as_bytes());
    for p in &map.positions {
        for c in p.to_array() {
            out.extend_from_slice(&c.to_be_bytes());
        }
    }
    out.extend_from_slice(format!("\nPOLYGONS {t} {}\n", 4 * t).as_bytes());
    for tri in map.triangles.chunks_exact(3) {
        out.extend_from_slice(&3i32.to_be_bytes());
        for &i in tri {
            out.extend_from_slice(&(i as i32).to_be_bytes());
        }
    }
    out.extend_from_slice(format!("\nPOINT_DATA {n}\n").as_bytes());
    for a in &map.arrays {
        out.extend_from_slice(
            format!("SCALARS {} float 1\nLOOKUP_TABLE default\n", a.name).as_bytes(),
        );
        for v in &a.values {
            out.extend_from_slice(&v.to_be_bytes());
        }
        out.push(b'\n');
    }
    out
}

/// Binary little-endian PLY: vertices with x, y, z and one float property per vertex
/// array, triangles as `vertex_indices`.
pub fn to_ply(map: &CortexMap, title: &str) -> Vec<u8> {
    let n = map.positions.len();
    let t = map.triangles.len() / 3;
    let mut h = String::from("ply\nformat binary_little_endian 1.0\n");
    for line in title.lines() {
        h.push_str(&format!("comment {line}\n"));
    }
    h.push_str("comment SPACE=RAS (world mm)\n");
    h.push_str(&format!(
        "element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
    ));
    for a in &map.arrays {
        h.push_str(&format!("property float {}\n", a.name));
    }
    h.push_str(&format!(
        "element face {t}\nproperty list uchar int vertex_indices\nend_header\n"
    ));
    let mut out = Vec::with_capacity(h.len() + n * 4 * (3 + map.arrays.len()) + t * 13);
    out.extend_from_slice(h.as_bytes());
    for (i, p) in map.positions.iter().enumerate() {
        for c in p.to_array() {
            out.extend_from_slice(&c.to_le_bytes());
        }
        for a in &map.arrays {
            out.extend_from_slice(&a.values[i].to_le_bytes());
        }
    }
    for tri in map.triangles.chunks_exact(3) {
        out.push(3);
        for &i in tri {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(id: usize, pos: [f64; 3], cost: Option<f64>) -> EntryRow {
        EntryRow {
            id,
            position: pos,
            heading: [0.0, 0.0, -1.0],
            sulcal_depth_mm: 1.5 + id as f64,
            line_feasible: cost.is_some() && id % 2 == 0,
            line_cost: None,
            curve_feasible: false,
            curve_cost: None,
            rrt_feasible: cost.is_some(),
            rrt_cost: cost,
            map_feasible: false,
            map_cost: None,
            search_end: None,
            map_exchange: false,
            map_second_look: false,
            map_refined: false,
            method: cost.map(|_| "rrt".to_string()),
            cost,
            length_mm: cost.map(|_| 50.0),
            min_dist_mm: vec![cost.map(|c| c * 10.0)],
            placement_tolerance_mm: None,
            rrt_first_iteration: Some(3),
            iterations_used: 0,
            failure: None,
            end: None,
            edges_evaluated: 10,
        }
    }

    fn square() -> Mesh {
        Mesh::new(
            vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(10.0, 0.0, 0.0),
                Vec3::new(0.0, 10.0, 0.0),
                Vec3::new(30.0, 30.0, 0.0),
            ],
            vec![0, 1, 2, 1, 3, 2],
        )
    }

    #[test]
    fn vertices_take_the_nearest_entry_within_the_radius() {
        let res = ResultsFile {
            cost_model: String::new(),
            obstacle_classes: vec!["vessels".into()],
            entries: vec![
                row(4, [1.0, 0.0, 0.0], Some(1.25)),
                row(7, [9.0, 0.5, 0.0], None),
            ],
        };
        let m = cortex_map(&square(), &res).unwrap();
        let get = |name: &str| &m.arrays.iter().find(|a| a.name == name).unwrap().values;
        assert_eq!(get("entry_id"), &vec![4.0, 7.0, -1.0, -1.0]);
        assert_eq!(get("status"), &vec![3.0, 1.0, 0.0, 0.0]);
        assert_eq!(get("cost")[0], 1.25);
        assert!(get("cost")[1].is_nan() && get("cost")[2].is_nan());
        assert_eq!(get("min_dist_vessels_mm")[0], 12.5);
        assert_eq!(get("sulcal_depth_mm")[1], 8.5);
        assert!(get("sulcal_depth_mm")[3].is_nan());
    }

    #[test]
    fn decimation_keeps_a_valid_coarse_mesh() {
        let mut grid = Vec::new();
        let mut idx = Vec::new();
        for y in 0..50 {
            for x in 0..50 {
                grid.push(Vec3::new(x as f32 * 0.5, y as f32 * 0.5, 0.0));
            }
        }
        for y in 0..49u32 {
            for x in 0..49u32 {
                let i = y * 50 + x;
                idx.extend([i, i + 1, i + 50, i + 1, i + 51, i + 50]);
            }
        }
        let m = Mesh::new(grid, idx);
        let (pos, tris) = decimate(&m, 2.0);
        assert!(pos.len() < 200 && pos.len() > 100, "{}", pos.len());
        assert!(!tris.is_empty() && tris.len() % 3 == 0);
        assert!(tris.iter().all(|&i| (i as usize) < pos.len()));
        for p in &pos {
            assert!(p[0] >= 0.0 && p[0] <= 24.5 && p[2] == 0.0);
        }
    }

    #[test]
    fn vtk_and_ply_have_the_declared_sizes() {
        let res = ResultsFile {
            cost_model: String::new(),
            obstacle_classes: vec!["vessels".into()],
            entries: vec![row(0, [0.0, 0.0, 0.0], Some(1.0))],
        };
        let m = cortex_map(&square(), &res).unwrap();
        let vtk = to_vtk(&m, "t");
        let head = String::from_utf8_lossy(&vtk[..80]).to_string();
        assert!(head.contains("SPACE=RAS") && head.contains("BINARY"));
        // header lines + 4×12 point bytes + 2×16 triangle bytes + 6 arrays × 4×4 bytes
        let text_len: usize = [
            "# vtk DataFile Version 4.2\n",
            "t SPACE=RAS\n",
            "BINARY\n",
            "DATASET POLYDATA\n",
            "POINTS 4 float\n",
            "\nPOLYGONS 2 8\n",
            "\nPOINT_DATA 4\n",
        ]
        .iter()
        .map(|s| s.len())
        .sum::<usize>()
            + m.arrays
                .iter()
                .map(|a| format!("SCALARS {} float 1\nLOOKUP_TABLE default\n", a.name).len() + 1)
                .sum::<usize>();
        assert_eq!(vtk.len(), text_len + 48 + 32 + m.arrays.len() * 16);
        let ply = to_ply(&m, "t");
        let end = b"end_header\n";
        let at = ply.windows(end.len()).position(|w| w == end).unwrap() + end.len();
        assert_eq!(ply.len() - at, 4 * 4 * (3 + m.arrays.len()) + 2 * 13);
    }
}
