//! `tripod`: batch rollouts to MCAP, file inspection, replay and recovery, and the robot:
//! bring-up, deployment, the hardware-in-the-loop robot. The command line lives in
//! [`tripod_cli`], so `python -m tripod_gym rollout` runs the same one.

fn main() {
    std::process::exit(tripod_cli::main(std::env::args_os()));
}
