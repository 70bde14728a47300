//! Cases as files: the built-in cases are the files under `cases/` (one each, the same names
//! as `Case::ALL`), a user's file runs like them (a changed camera and plant, a conveyor, a
//! tabulated path), and a bad file is an error that names what is wrong.

use std::path::PathBuf;

use kvs_sim::suite::{run_robot, Case, CaseSpec, Law, Robot, Vision};

fn cases_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("cases")
}

#[test]
fn the_built_in_cases_are_the_files_and_the_files_are_the_built_in_cases() {
    let mut files: Vec<String> = std::fs::read_dir(cases_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    files.sort();
    let mut names: Vec<String> = Case::ALL.iter().map(|c| c.name().to_string()).collect();
    names.sort();
    assert_eq!(files, names);
    for c in Case::ALL {
        let f = CaseSpec::from_file(&cases_dir().join(format!("{}.toml", c.name()))).unwrap();
        assert_eq!(&CaseSpec { folder: None, ..f }, c.spec(), "{}", c.name());
        assert!(
            !c.spec().description.is_empty(),
            "{} has no description",
            c.name()
        );
    }
}

fn temp(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("kvs-case-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_users_case_file_runs_like_a_built_in_one() {
    let p = temp(
        "slow_heavy.toml",
        "name = \"slow_heavy\"\n[camera]\nrate_hz = 20.0\nlatency = 0.05\n\
         [plant]\npayload = { mass = 1.5 }\n[criteria]\nconverge_deadline = 3.0\n",
    );
    let case = Case::from_file(&p).unwrap();
    assert_eq!(case.name(), "slow_heavy");
    // Read twice, kept once.
    assert!(std::ptr::eq(
        case.spec(),
        Case::from_file(&p).unwrap().spec()
    ));
    let sc = case.scenario(3).unwrap();
    assert!((sc.camera.period - 0.05).abs() < 1e-12 && (sc.camera.latency - 0.05).abs() < 1e-12);
    assert_eq!(sc.plant.payload.unwrap().mass, 1.5);
    let r = run_robot(
        Robot::M16ib,
        case,
        Law::Tailored,
        3,
        None,
        None,
        Vision::Simulated,
    )
    .unwrap();
    assert!(r.ok, "{:?}", r.failed);
    assert_eq!(r.case, case);
}

#[test]
fn conveyor_and_tabulated_targets_move_the_start_with_them() {
    let conveyor = temp(
        "conveyor.toml",
        "name = \"belt\"\nrobot = \"ur10\"\nduration = 5.0\n\
         settings = ['vsdc.model={kind=\"constant_velocity\", accel_psd=1e-2}']\n\
         [target]\nkind = \"conveyor\"\nstart = [0.8, -0.2, 0.5]\n\
         rpy = [0.0, -2.356194490192345, 3.141592653589793]\nvelocity = [0.0, 0.08, 0.0]\n",
    );
    let case = Case::from_file(&conveyor).unwrap();
    assert!(Robot::Ur10.has_case(case) && !Robot::M16ib.has_case(case));
    let r = run_robot(
        Robot::Ur10,
        case,
        Law::Jacobian,
        1,
        None,
        None,
        Vision::Simulated,
    )
    .unwrap();
    assert!(r.ok && r.time_out_of_view == 0.0, "{:?}", r.failed);
    // A straight 0.2 m path sampled every 0.1 s, read from the CSV next to the file.
    let mut csv = String::from("t,x,y,z,roll,pitch,yaw\n");
    for k in 0..=60 {
        let t = k as f64 * 0.1;
        csv.push_str(&format!(
            "{t},1.2,{},1.2,0.0,2.356194490192345,0.0\n",
            -0.1 + 0.2 * t / 6.0
        ));
    }
    temp("path.csv", &csv);
    let tab = temp(
        "tab.toml",
        "name = \"recorded\"\nduration = 6.0\n\
         settings = ['vsdc.model={kind=\"constant_velocity\", accel_psd=1e-2}']\n\
         [target]\nkind = \"tabulated\"\nfile = \"path.csv\"\n",
    );
    let case = Case::from_file(&tab).unwrap();
    let r = run_robot(
        Robot::M16ib,
        case,
        Law::Tailored,
        1,
        None,
        None,
        Vision::Simulated,
    )
    .unwrap();
    assert!(r.ok, "{:?}", r.failed);
}

#[test]
fn a_bad_case_file_names_what_is_wrong() {
    let bad = |name: &str, text: &str, says: &str| {
        let e = Case::from_file(&temp(name, text)).unwrap_err();
        assert!(e.contains(says), "{name}: {e}");
    };
    bad(
        "unknown.toml",
        "name = \"x\"\n[camera]\nlatncy = 0.1\n",
        "latncy",
    );
    bad(
        "negative.toml",
        "name = \"x\"\n[camera]\nlatency = -0.1\n",
        "camera",
    );
    bad("builtin.toml", "name = \"nominal\"\n", "built-in");
    bad("noname.toml", "[camera]\nlatency = 0.1\n", "name");
    bad("robot.toml", "name = \"x\"\nrobot = \"kuka\"\n", "robot");
    bad(
        "kind.toml",
        "name = \"x\"\n[target]\nkind = \"conveyor\"\n",
        "start",
    );
    bad(
        "both.toml",
        "name = \"x\"\n[camera]\nrate_hz = 10.0\nperiod = 0.1\n",
        "not both",
    );
    bad(
        "nan.toml",
        "name = \"x\"\n[plant]\nflex_hz = nan\n",
        "plant",
    );
    let missing = Case::from_file(std::path::Path::new("/nonexistent/case.toml")).unwrap_err();
    assert!(missing.contains("/nonexistent/case.toml"), "{missing}");
    let e = Case::from_name_or_file("nope").unwrap_err();
    assert!(e.contains("nominal") && e.contains(".toml"), "{e}");
    // The tabulated file's errors come when the scenario is built.
    let p = temp(
        "tab_bad.toml",
        "name = \"t\"\n[target]\nkind = \"tabulated\"\nfile = \"none.csv\"\n",
    );
    let e = Case::from_file(&p)
        .unwrap()
        .scenario(1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("target.file"), "{e}");
}
