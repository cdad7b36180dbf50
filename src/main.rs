fn main() {
    println!("pfem {}", env!("CARGO_PKG_VERSION"));
}
