//! `tripod`: batch rollouts to MCAP, file inspection, replay and recovery. The command line
//! lives in [`tripod_datasets::cli`], so `python -m tripod_gym rollout` runs the same one.

fn main() {
    std::process::exit(tripod_datasets::cli::main(std::env::args_os()));
}
