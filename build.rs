//! Compiles `proto/egomap/v1/*.proto` with protox (no system protoc) once schemas exist.
fn main() {
    println!("cargo:rerun-if-changed=proto");
}
