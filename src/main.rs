mod report;
fn main() {}
#[cfg(test)]
mod tests {
    use super::report::plots::*;
    #[test]
    fn plots_render() {
        let dir = tempfile::tempdir().unwrap();
        let fp = vec![vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]];
        let floor = Floor { footprints: &fp, bounds: [0.0, 0.0, 10.0, 5.0] };
        let pts = vec![[2.0, 2.0], [5.0, 3.0], [8.0, 2.5]];
        trajectories(&dir.path().join("t.png"), "t", &floor, &[Series { name: "gt", points: &pts }]).unwrap();
        graph(&dir.path().join("g.png"), "g", &floor, &pts, &[(0, 1), (1, 2)], Some(&[1.0, 2.0, 3.0])).unwrap();
        bars(&dir.path().join("b.png"), "b", "x", "y", &["a".into(), "b".into()], &[1.0, 2.0]).unwrap();
        lines(&dir.path().join("l.png"), "l", "x", "y", &[Series { name: "s", points: &pts }], true).unwrap();
        heatmap(&dir.path().join("h.png"), "h", 2, 3, &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        std::fs::copy(dir.path().join("t.png"), "/tmp/t.png").unwrap();
        std::fs::copy(dir.path().join("l.png"), "/tmp/l.png").unwrap();
    }
}
