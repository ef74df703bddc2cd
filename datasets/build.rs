//! Compiles `proto/tripod_gym/rollout.proto`, the one statement of the recording's messages,
//! into their Rust types and into the descriptor set every file embeds as its schema.

use std::path::PathBuf;

use prost::Message;

fn main() {
    let proto = "tripod_gym/rollout.proto";
    println!("cargo:rerun-if-changed=proto/{proto}");
    let files =
        protox::compile([proto], ["proto"]).expect("proto/tripod_gym/rollout.proto compiles");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    // The embedded schema carries no comments and no JSON names: readers need neither, and
    // it stays byte-identical to what format version 1 has always embedded.
    let mut embedded = files.clone();
    for file in &mut embedded.file {
        file.source_code_info = None;
        for message in &mut file.message_type {
            for field in &mut message.field {
                field.json_name = None;
            }
        }
    }
    std::fs::write(out.join("rollout.fds"), embedded.encode_to_vec()).expect("OUT_DIR is writable");
    prost_build::Config::new()
        .compile_fds(files)
        .expect("prost-build generates the message types");
}
