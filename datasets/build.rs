//! Compiles `proto/tripod_gym/rollout.proto`, the one statement of the recording's messages,
//! and `robot.proto` (what a deployed run adds) into their Rust types and into the
//! descriptor sets the files embed as their schemas (one per .proto file).

use std::path::PathBuf;

use prost::Message;

fn main() {
    let protos = ["tripod_gym/rollout.proto", "tripod_gym/robot.proto"];
    for proto in protos {
        println!("cargo:rerun-if-changed=proto/{proto}");
    }
    let files = protox::compile(protos, ["proto"]).expect("proto/tripod_gym/*.proto compile");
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
    for proto in protos {
        let mut one = embedded.clone();
        one.file.retain(|f| f.name() == proto);
        let stem = proto
            .trim_start_matches("tripod_gym/")
            .trim_end_matches(".proto");
        std::fs::write(out.join(format!("{stem}.fds")), one.encode_to_vec())
            .expect("OUT_DIR is writable");
    }
    prost_build::Config::new()
        .compile_fds(files)
        .expect("prost-build generates the message types");
}
