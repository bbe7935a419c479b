//! Bad input as a new user would type it: every case gives one line on
//! stderr naming the cause, exit code 2, and no panic.

use crate::util::{refspread, scenario_file, scratch};

#[test]
fn a_missing_scenario_file_names_the_path_and_the_built_ins() {
    refspread(&["simulate", "--scenario", "no/such/file.toml"]).refused(&[
        "no/such/file.toml",
        "no such file",
        "thesis",
    ]);
    refspread(&["reference", "--scenario", "thesys"]).refused(&["thesys", "built-in"]);
}

#[test]
fn a_typo_in_a_scenario_key_names_the_key() {
    let dir = scratch("err-typo");
    let f = scenario_file(&dir, "typo", &[("mass = 2.0", "mas = 2.0")]);
    refspread(&["simulate", "--scenario", &f]).refused(&["block.mas", "unknown key"]);
}

#[test]
fn non_physical_values_name_the_key() {
    let dir = scratch("err-values");
    let neg = scenario_file(&dir, "neg", &[("mass = 2.0", "mass = -2.0")]);
    refspread(&["reference", "--scenario", &neg]).refused(&["block.mass", "> 0"]);
    let nan = scenario_file(&dir, "nan", &[("mass = 1.5", "mass = nan")]);
    refspread(&["jump-gains", "--scenario", &nan]).refused(&["plank.mass", "finite"]);
    let syntax = scenario_file(&dir, "syntax", &[("[plank]", "[plank")]);
    refspread(&["simulate", "--scenario", &syntax]).refused(&["syntax.toml"]);
}

#[test]
fn a_tall_block_violates_2_19_and_is_refused() {
    // psi < pi/2: for a block alone psi > pi/2 only when l_B < sqrt(2) L_B.
    let dir = scratch("err-psi");
    let f = scenario_file(
        &dir,
        "tall",
        &[
            ("length = 0.6", "length = 0.3"),
            ("height = 0.2", "height = 1.0"),
        ],
    );
    refspread(&["reference", "--scenario", &f]).refused(&["psi", "pi/2", "(2.19)"]);
    refspread(&["simulate", "--scenario", &f]).refused(&["superfluous"]);
}

#[test]
fn a_perturbation_that_misses_the_plank_is_a_validity_domain_error() {
    let dir = scratch("err-miss");
    let f = scenario_file(
        &dir,
        "miss",
        &[
            (
                "direction = ",
                "direction = [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
            ),
            ("eps = ", "eps = 1.0"),
        ],
    );
    refspread(&["simulate", "--scenario", &f]).refused(&[
        "not on the plank",
        "x_l",
        "--ignore-domain",
    ]);
}

#[test]
fn a_perturbation_that_turns_the_block_over_is_refused_at_t0() {
    refspread(&["simulate", "--case", "case1", "--eps", "10"])
        .refused(&["initial state", "turned over"]);
}

#[test]
fn bad_numbers_and_names_on_the_command_line() {
    refspread(&["simulate", "--eps", "nan"]).refused(&["--eps", "finite"]);
    refspread(&["simulate", "--eps", "-1"]).refused(&["--eps", ">= 0"]);
    refspread(&["simulate", "--eps", "abc"]).refused(&["abc", "--eps"]);
    refspread(&["simulate", "--case", "case4"]).refused(&["case4", "case1, case2, case3"]);
    refspread(&["simulate", "--loop", "half"]).refused(&["half"]);
    refspread(&["simulate", "--times", "0.5,7"]).refused(&["--times", "7"]);
    refspread(&["simulate", "--frobnicate"]).refused(&["--frobnicate"]);
    refspread(&["simulat"]).refused(&["simulat"]);
}

#[test]
fn an_output_path_that_is_a_file_is_refused() {
    let dir = scratch("err-out");
    let file = dir.join("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    for command in ["simulate", "run", "latency", "soak"] {
        refspread(&[command, "--out", file.to_str().unwrap()]).refused(&["not-a-dir"]);
    }
}

#[test]
fn the_ground_model_is_refused_by_plank_block_commands() {
    refspread(&["simulate", "--scenario", "ground"]).refused(&["plank-block"]);
}
