fn main() {
    std::process::exit(refspread_bench::main());
}
