//! `sononav`: the umbrella CLI for offline work (interfaces today; phantom, train, evaluate,
//! reconstruct, bag and launch join as they land).

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use sononav_msgs::schema;

#[derive(Parser)]
#[command(name = "sononav", version, about = "Autonomous robotic spine sonography (Li et al., T-MRB 2022)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// ROS 2 interfaces sononav speaks.
    Msgs {
        #[command(subcommand)]
        command: MsgsCommand,
    },
}

#[derive(Subcommand)]
enum MsgsCommand {
    /// List every known interface type.
    List,
    /// Print the `.msg` definition of a type (e.g. sensor_msgs/msg/Image).
    Show { type_name: String },
    /// Print the rosbag2 `ros2msg` schema text of a type (definition plus dependencies).
    Schema { type_name: String },
}

fn main() -> anyhow::Result<()> {
    run(Cli::parse())
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Msgs { command } => match command {
            MsgsCommand::List => {
                for t in schema::known_types() {
                    let (pkg, name) = t.split_once('/').context("type names are pkg/Type")?;
                    let kind = if name.contains('_') && pkg == "sononav_msgs" { "action" } else { "msg" };
                    println!("{pkg}/{kind}/{name}");
                }
            }
            MsgsCommand::Show { type_name } => match schema::definition(&type_name) {
                Some(text) => print!("{text}"),
                None => bail!("unknown type {type_name:?}; `sononav msgs list` shows the known ones"),
            },
            MsgsCommand::Schema { type_name } => {
                let text = schema::ros2msg_schema(&type_name)
                    .with_context(|| format!("{type_name:?}; `sononav msgs list` shows the known ones"))?;
                print!("{text}");
            }
        },
    }
    Ok(())
}
