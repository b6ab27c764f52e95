//! `echoslam worlds list | show NAME --png FILE`.

use crate::report::plots::{self, Floor, Series};
use anyhow::{Context, Result};
use clap::Subcommand;
use echoslam_worlds::World;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum WorldsCommand {
    /// List the bundled worlds with their size, triangle count and routes.
    List,
    /// Describe one world (bundled name or a world file) and optionally draw its floor plan with routes.
    Show {
        /// Bundled world name or path to a world TOML file.
        name: String,
        /// Write the floor plan with its routes to this PNG file.
        #[arg(long)]
        png: Option<PathBuf>,
    },
}

/// Loads a world by bundled name, or from a file when `name` is a path that exists.
pub fn load_world(name: &str) -> Result<World> {
    let path = std::path::Path::new(name);
    // A folder of that name (a results folder, say) does not hide the bundled world.
    if path.is_file() {
        World::load(path).with_context(|| format!("loading world file {name}"))
    } else {
        World::bundled(name).with_context(|| {
            format!("'{name}' is neither a file nor a bundled world ({})", echoslam_worlds::bundled_names().join(", "))
        })
    }
}

pub fn run(command: WorldsCommand) -> Result<()> {
    match command {
        WorldsCommand::List => {
            println!("{:<16} {:>14} {:>10}  routes", "world", "size (m)", "triangles");
            for name in echoslam_worlds::bundled_names() {
                let world = World::bundled(name)?;
                let b = world.floor_plan.bounds;
                let routes: Vec<&str> = world.routes.iter().map(|r| r.name.as_str()).collect();
                println!(
                    "{:<16} {:>6.1} × {:<6.1} {:>10}  {}",
                    name,
                    b[2] - b[0],
                    b[3] - b[1],
                    world.triangle_count(),
                    routes.join(", ")
                );
            }
            Ok(())
        }
        WorldsCommand::Show { name, png } => {
            let world = load_world(&name)?;
            let b = world.floor_plan.bounds;
            println!("world {}: {:.1} × {:.1} m, ceiling {:.2} m", world.name, b[2] - b[0], b[3] - b[1], world.height_m);
            println!("{} triangles, {} objects, {} materials", world.triangle_count(), world.objects.len(), world.materials.len());
            for route in &world.routes {
                println!("route {:<16} {:>3} points, {:>7.1} m, {}", route.name, route.points.len(), route.length_m(), if route.closed { "loop" } else { "open" });
            }
            if let Some(png) = png {
                let mut closed: Vec<Vec<[f64; 2]>> = Vec::new();
                for route in &world.routes {
                    let mut points = route.points.clone();
                    if route.closed {
                        if let Some(first) = points.first().copied() {
                            points.push(first);
                        }
                    }
                    closed.push(points);
                }
                let series: Vec<Series> =
                    world.routes.iter().zip(&closed).map(|(r, p)| Series { name: &r.name, points: p }).collect();
                let floor = Floor { footprints: &world.floor_plan.footprints, bounds: world.floor_plan.bounds };
                plots::trajectories(&png, &format!("{} — floor plan and routes", world.name), &floor, &series)?;
                println!("wrote {}", png.display());
            }
            Ok(())
        }
    }
}
