//! Compiles `proto/egomap/v1/*.proto` with protox (a pure-Rust protobuf compiler: no system
//! `protoc`) and generates the Rust types with prost-build. Also writes the encoded
//! `FileDescriptorSet` (with imports) that MCAP channels and Zenoh clients use as the schema.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto");
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    let mut files: Vec<PathBuf> = std::fs::read_dir("proto/egomap/v1")?
        .map(|entry| entry.map(|e| e.path()))
        .collect::<Result<_, _>>()?;
    files.retain(|p| p.extension().is_some_and(|e| e == "proto"));
    files.sort();
    // The embedded schema leaves out source info (comments, spans): it is repeated in every
    // MCAP schema record. The generated Rust code keeps the comments as docs.
    let compile = |source_info: bool| -> Result<protox::Compiler, protox::Error> {
        let mut compiler = protox::Compiler::new(["proto"])?;
        compiler
            .include_imports(true)
            .include_source_info(source_info);
        compiler.open_files(&files)?;
        Ok(compiler)
    };
    std::fs::write(
        out_dir.join("egomap_v1_descriptor.bin"),
        compile(false)?.encode_file_descriptor_set(),
    )?;
    let compiler = compile(true)?;
    prost_build::Config::new()
        .enable_type_names()
        .compile_fds(compiler.file_descriptor_set())?;
    Ok(())
}
