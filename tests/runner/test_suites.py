"""Suite files: the shipped ones load for every profile; bad ones fail with file, line and key."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hrgl_bench.agents.registry import HIERARCHICAL, METHOD_BASES
from hrgl_bench.envs.config import TaskConfig, task_config_for_map
from hrgl_bench.maps.uavsim_png import MapImportWarning
from hrgl_bench.runner.profiles import PROFILES
from hrgl_bench.runner.suites import (
    SuiteError,
    UnknownNameError,
    available_suites,
    find_suite,
    load_suite,
    select_methods,
)
from hrgl_bench.runner.tomlkeys import KeyLines

ROOT = Path(__file__).resolve().parents[2]
SUITES = ROOT / "suites"

MINIMAL = """\
[suite]
description = "a test suite"
map = "urban"
milestone = 0.65
seeds = [0, 1]

[env]
battery_range = [50, 100]
sensor_half_size = 2
global_pool = 3
subgoal_horizon = 10
max_steps = 100

[learner]
lr = 1e-4

[hierarchy]
lambda_adj = 1.0

[methods.hrl]
[methods.flat]
[methods.greedy]
[methods.hrgl-no-target]
base = "hrgl"
params = { landmarks = { use_target = false } }

[profiles.smoke]
total_env_steps = 400
eval_every = 200

[profiles.quick]
total_env_steps = 4000
eval_every = 2000

[profiles.standard]
total_env_steps = 8000
eval_every = 4000
seeds = 4

[profiles.paper]
total_env_steps = 40000
eval_every = 20000
"""


def write_suite(tmp_path: Path, text: str, name: str = "mine") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def line_of(text: str, fragment: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), start=1) if fragment in line)


def expect_error(tmp_path: Path, text: str, key: str, fragment: str, message: str) -> SuiteError:
    path = write_suite(tmp_path, text)
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    err = info.value
    assert err.path == str(path)
    assert err.key == key
    assert err.line == line_of(text, fragment), str(err)
    assert message in err.message, str(err)
    assert str(err).startswith(f"{path}:{err.line}: {key}: ")
    return err


# --- the shipped suites ---------------------------------------------------------------------------------------


EXPECTED_SUITES = {"urban", "industrial", "mahan", "metropolis", "generalisation", "urban-lambda", "mahan-landmarks",
                   "urban-lossform", "mahan-lossform"}


def test_every_expected_suite_is_shipped():
    assert set(available_suites([SUITES])) >= EXPECTED_SUITES


@pytest.mark.parametrize("name", sorted(EXPECTED_SUITES))
def test_shipped_suite_loads_and_expands_for_every_profile(name):
    suite = load_suite(SUITES / f"{name}.toml")
    assert suite.name == name
    assert set(suite.profiles) == set(PROFILES)
    for profile in PROFILES:
        jobs = suite.jobs(profile)
        seeds = suite.profiles[profile].seeds or len(suite.header.seeds)
        assert len(jobs) == len(suite.methods) * seeds
        assert sorted({j.seed for j in jobs}) == list(range(seeds))
        assert {j.task.milestones for j in jobs} == {(suite.milestone,)}


@pytest.mark.parametrize("name,milestone", [("urban", 0.65), ("mahan", 0.55)])
def test_paper_milestones(name, milestone):
    assert load_suite(SUITES / f"{name}.toml").milestone == milestone


@pytest.mark.parametrize("name", ["urban", "industrial", "mahan", "metropolis"])
def test_main_suites_run_every_method_with_no_per_method_tuning(name):
    suite = load_suite(SUITES / f"{name}.toml")
    assert sorted(m.base for m in suite.methods.values()) == sorted(METHOD_BASES)
    assert all(not m.params for m in suite.methods.values()), "main suites set hyper-parameters once, shared"
    # The layered parameters of the three hierarchical methods are identical: only the family differs.
    for profile in PROFILES:
        resolved = [suite.method_params(m, profile) for m in HIERARCHICAL]
        assert resolved[0] == resolved[1] == resolved[2]


@pytest.mark.parametrize("ablation,parent", [("urban-lambda", "urban"), ("mahan-landmarks", "mahan")])
def test_ablation_suites_share_their_parents_settings(ablation, parent):
    a, p = load_suite(SUITES / f"{ablation}.toml"), load_suite(SUITES / f"{parent}.toml")
    assert (a.task, a.subgoal_horizon, a.learner, a.hierarchy) == (p.task, p.subgoal_horizon, p.learner, p.hierarchy)
    assert a.profiles == p.profiles
    assert a.header.seeds == p.header.seeds and a.ablation is not None


@pytest.mark.parametrize("name,parent", [("urban-lossform", "urban"), ("mahan-lossform", "mahan")])
def test_loss_form_suites_differ_from_their_parent_only_in_loss_form(name, parent):
    a, p = load_suite(SUITES / f"{name}.toml"), load_suite(SUITES / f"{parent}.toml")
    assert (a.task, a.subgoal_horizon, a.learner, a.hierarchy) == (p.task, p.subgoal_horizon, p.learner, p.hierarchy)
    assert a.profiles == p.profiles and a.header.seeds == p.header.seeds
    forms = {m.name: (m.base, m.params) for m in a.methods.values()}
    assert forms == {"hrl": ("hrl", {}), "achmp-q": ("achmp", {"loss_form": "q"}),
                     "hrgl-q": ("hrgl", {"loss_form": "q"}),
                     "achmp-selection": ("achmp", {"loss_form": "selection"}),
                     "hrgl-selection": ("hrgl", {"loss_form": "selection"})}


def test_lambda_sweep_differs_only_in_lambda():
    suite = load_suite(SUITES / "urban-lambda.toml")
    assert suite.ablation.parameter == "lambda_adj"
    values = sorted(m.params["lambda_adj"] for m in suite.methods.values())
    assert values[0] == 0.0 and len(set(values)) == len(values) >= 3
    assert all(set(m.params) == {"lambda_adj"} for m in suite.methods.values())


def test_generalisation_suite_evaluates_on_unseen_maps_of_one_size():
    suite = load_suite(SUITES / "generalisation.toml")
    gen = suite.generalisation
    assert gen is not None and not set(gen.train_maps) & set(gen.eval_maps)
    jobs = suite.jobs("smoke")
    assert all(j.eval_task is not None and j.eval_task.map in gen.eval_maps for j in jobs)
    assert all(j.task.map in gen.train_maps for j in jobs)
    sizes = {m.split(":")[1] for m in (*gen.train_maps, *gen.eval_maps)}
    assert len(sizes) == 1


def test_k_reaches_subgoal_horizon_and_adjacency(tmp_path):
    suite = load_suite(write_suite(tmp_path, MINIMAL))
    params = suite.method_params("hrgl-no-target", "quick")
    assert params["subgoal_horizon"] == 10 and params["adjacency"]["k_steps"] == 10
    assert params["landmarks"] == {"use_target": False}
    assert params["high"]["lr"] == 1e-4 and params["low"]["lr"] == 3e-4  # the low level keeps its own rate
    assert suite.method_params("flat", "quick") == {"lr": 1e-4}
    assert suite.method_params("greedy", "quick") == {}


def test_seeds_extend_past_the_list(tmp_path):
    suite = load_suite(write_suite(tmp_path, MINIMAL))
    assert suite.seeds() == (0, 1)
    assert suite.seeds(1) == (0,)
    assert suite.seeds(4) == (0, 1, 2, 3)
    # A profile's seed count extends the list the same way; --seeds still wins.
    assert sorted({j.seed for j in suite.jobs("standard")}) == [0, 1, 2, 3]
    assert sorted({j.seed for j in suite.jobs("standard", seeds=1)}) == [0]
    assert sorted({j.seed for j in suite.jobs("quick")}) == [0, 1]


# --- errors: file, line and key -------------------------------------------------------------------------------


def test_unknown_key(tmp_path):
    text = MINIMAL.replace("sensor_half_size = 2", "sensor_halfsize = 2")
    err = expect_error(tmp_path, text, "env.sensor_halfsize", "sensor_halfsize", "unknown key")
    assert "sensor_half_size" in err.message  # the valid keys are listed


def test_unknown_top_level_table(tmp_path):
    expect_error(tmp_path, MINIMAL + "\n[extra]\nx = 1\n", "extra", "[extra]", "unknown key")


def test_wrong_type(tmp_path):
    text = MINIMAL.replace("sensor_half_size = 2", 'sensor_half_size = "two"')
    expect_error(tmp_path, text, "env.sensor_half_size", "sensor_half_size", "expected an integer")


def test_wrong_type_inside_a_list(tmp_path):
    text = MINIMAL.replace("battery_range = [50, 100]", 'battery_range = [50, "many"]')
    expect_error(tmp_path, text, "env.battery_range[1]", "battery_range", "expected an integer")


def test_bad_value_in_a_table_check_points_at_the_field(tmp_path):
    text = MINIMAL.replace("milestone = 0.65", "milestone = 1.5")
    expect_error(tmp_path, text, "suite.milestone", "milestone = 1.5", "milestone must lie in (0, 1]")


def test_bad_value_of_a_task_parameter(tmp_path):
    text = MINIMAL.replace("battery_range = [50, 100]", "battery_range = [100, 50]")
    expect_error(tmp_path, text, "env.battery_range", "battery_range", "battery_range must satisfy")


def test_bad_learner_value(tmp_path):
    text = MINIMAL.replace("lr = 1e-4", "lr = -1.0")
    expect_error(tmp_path, text, "learner.lr", "lr = -1.0", "lr must be > 0")


def test_unknown_key_in_method_params(tmp_path):
    text = MINIMAL.replace("landmarks = { use_target = false }", "landmarks = { use_targets = false }")
    expect_error(tmp_path, text, "methods.hrgl-no-target.params.landmarks.use_targets", "use_targets",
                 "unknown key")


def test_bad_method_param_value(tmp_path):
    text = MINIMAL.replace("[methods.hrl]", "[methods.hrl]\nparams = { lambda_adj = -2.0 }")
    expect_error(tmp_path, text, "methods.hrl.params.lambda_adj", "lambda_adj = -2.0", "must be >= 0")


def test_unknown_method_base_lists_the_valid_ones(tmp_path):
    text = MINIMAL.replace('base = "hrgl"', 'base = "hrgl2"')
    err = expect_error(tmp_path, text, "methods.hrgl-no-target.base", 'base = "hrgl2"', "unknown method 'hrgl2'")
    assert all(b in err.message for b in METHOD_BASES)


def test_reference_methods_take_no_params(tmp_path):
    text = MINIMAL.replace("[methods.greedy]", "[methods.greedy]\nparams = { lr = 1.0 }")
    expect_error(tmp_path, text, "methods.greedy.params.lr", "params = { lr = 1.0 }", "takes no parameters")


def test_runner_owned_keys_are_refused(tmp_path):
    text = MINIMAL.replace("lr = 1e-4", "lr = 1e-4\nseed = 3")
    expect_error(tmp_path, text, "learner.seed", "seed = 3", "set by the runner")


def test_k_is_set_once(tmp_path):
    text = MINIMAL.replace("lambda_adj = 1.0", "lambda_adj = 1.0\nsubgoal_horizon = 5")
    expect_error(tmp_path, text, "hierarchy.subgoal_horizon", "subgoal_horizon = 5", "[env].subgoal_horizon")


def test_missing_profile(tmp_path):
    text = MINIMAL.replace("[profiles.paper]\ntotal_env_steps = 40000\neval_every = 20000\n", "")
    expect_error(tmp_path, text, "profiles", "[profiles.smoke]", "missing: paper")


def test_unknown_profile(tmp_path):
    expect_error(tmp_path, MINIMAL + "\n[profiles.huge]\ntotal_env_steps = 1\neval_every = 1\n",
                 "profiles.huge", "[profiles.huge]", "valid keys: smoke, quick, standard, paper")


def test_bad_profile_value(tmp_path):
    text = MINIMAL.replace("total_env_steps = 4000\n", "total_env_steps = 0\n")
    expect_error(tmp_path, text, "profiles.quick.total_env_steps", "total_env_steps = 0", "must be >= 1")


def test_unknown_map(tmp_path):
    text = MINIMAL.replace('map = "urban"', 'map = "atlantis"')
    expect_error(tmp_path, text, "suite.map", 'map = "atlantis"', "unknown map name 'atlantis'")


def test_generalisation_maps_must_be_unseen_and_one_size(tmp_path):
    base = MINIMAL.replace('map = "urban"\n', "")
    table = '\n[generalisation]\ntrain_maps = ["generated:20x20:seed=1"]\neval_maps = ["generated:{}:seed={}"]\n'
    expect_error(tmp_path, base + table.format("20x20", 1), "generalisation", "[generalisation]", "unseen")
    sizes = base + table.format("24x24", 2)
    expect_error(tmp_path, sizes, "generalisation.train_maps[0]", "train_maps", "one size")


def test_toml_syntax_error_names_the_line(tmp_path):
    text = MINIMAL.replace("lr = 1e-4", "lr = = 1e-4")
    path = write_suite(tmp_path, text)
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    assert info.value.line == line_of(text, "lr = = 1e-4")
    assert "invalid TOML" in str(info.value)


def test_paper_figures_name_suite_methods(tmp_path):
    text = MINIMAL + '\n[paper]\nsource = "Table 9"\nachmp = { steps = 3 }\n'
    expect_error(tmp_path, text, "paper.achmp", "achmp = { steps = 3 }", "not a method of this suite")


# --- names ----------------------------------------------------------------------------------------------------


def test_unknown_suite_lists_the_valid_ones():
    with pytest.raises(UnknownNameError) as info:
        find_suite("atlantis", [SUITES])
    assert "unknown suite 'atlantis'" in str(info.value)
    assert all(name in str(info.value) for name in EXPECTED_SUITES)


def test_unknown_method_lists_the_valid_ones(tmp_path):
    suite = load_suite(write_suite(tmp_path, MINIMAL))
    with pytest.raises(UnknownNameError) as info:
        select_methods([suite], ["hrgl", "flat"])
    assert "unknown method 'hrgl'" in str(info.value)
    assert "hrgl-no-target" in str(info.value) and "greedy" in str(info.value)
    assert select_methods([suite], ["flat", "greedy"]) == {"mine": ["flat", "greedy"]}


def test_cli_reports_a_bad_suite_with_file_line_and_key(tmp_path):
    text = MINIMAL.replace("global_pool = 3", "global_pool = 3.5")
    path = write_suite(tmp_path, text)
    proc = subprocess.run([sys.executable, "-m", "hrgl_bench.cli", "run", "--suite", str(path), "--profile", "smoke",
                           "--run", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert f"{path}:{line_of(text, 'global_pool')}: env.global_pool: expected an integer" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_cli_unknown_suite_and_method(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "hrgl_bench.cli", "run", "--suite", "atlantis", "--profile",
                           "smoke"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 2 and "unknown suite 'atlantis' (valid: " in proc.stderr and "urban" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "hrgl_bench.cli", "run", "--suite", "urban", "--methods", "hrgl9",
                           "--profile", "smoke", "--run", str(tmp_path / "o")], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert proc.returncode == 2 and "unknown method 'hrgl9'" in proc.stderr and "boustrophedon" in proc.stderr


# --- the shared layer: _shared.toml under every suite beside it ----------------------------------------------


SHARED = """\
[env]
action_mask = "return"

[learner]
lr = 1e-4
gamma = 0.95

[hierarchy]
lambda_adj = 0.5

[profiles.smoke]
total_env_steps = 400
eval_every = 200

[profiles.quick]
total_env_steps = 4000
eval_every = 2000
hierarchy = { adjacency = { pretrain_after_steps = 1000, retrain_epochs = 3 } }

[profiles.standard]
total_env_steps = 8000
eval_every = 4000

[profiles.paper]
total_env_steps = 40000
eval_every = 20000

[scale.large.profiles.standard]
total_env_steps = 16000
final_episodes = 7
"""

OWN = """\
[suite]
map = "urban"
seeds = [0, 1]

[learner]
gamma = 0.9

[methods.hrl]
[methods.flat]
"""


def write_pair(tmp_path: Path, shared: str = SHARED, own: str = OWN) -> tuple[Path, Path]:
    return write_suite(tmp_path, shared, name="_shared"), write_suite(tmp_path, own)


def test_a_suite_key_overrides_the_shared_one_and_the_rest_is_shared(tmp_path):
    _, path = write_pair(tmp_path, own=OWN + '\n[profiles.quick]\nhierarchy = { adjacency = { retrain_epochs = 5 } }\n')
    suite = load_suite(path)
    assert suite.learner == {"lr": 1e-4, "gamma": 0.9}  # gamma is the suite's, lr the shared one
    assert suite.task.action_mask == "return" and suite.hierarchy == {"lambda_adj": 0.5}
    # Inline tables merge key by key: the suite changes one adjacency key, the shared other one stays.
    assert suite.profiles["quick"].hierarchy == {"adjacency": {"pretrain_after_steps": 1000, "retrain_epochs": 5}}
    assert suite.profiles["quick"].train.total_env_steps == 4000


def test_the_task_starts_from_the_maps_preset(tmp_path):
    _, path = write_pair(tmp_path, own=OWN.replace('"urban"', '"industrial"'))
    task = load_suite(path).task
    assert (task.battery_range, task.global_pool) == (task_config_for_map("industrial").battery_range,
                                                       task_config_for_map("industrial").global_pool)
    assert (task.battery_range, task.global_pool) != (TaskConfig().battery_range, TaskConfig().global_pool)
    _, path = write_pair(tmp_path, own=OWN + "\n[env]\nglobal_pool = 2\n")
    assert load_suite(path).task.global_pool == 2  # a suite's [env] departs from the preset


def test_a_scale_lies_between_the_shared_tables_and_the_suite(tmp_path):
    _, path = write_pair(tmp_path, own=OWN.replace("seeds = [0, 1]", 'seeds = [0, 1]\nscale = "large"'))
    suite = load_suite(path)
    assert suite.profiles["standard"].train.total_env_steps == 16000
    assert suite.profiles["standard"].final_episodes == 7
    assert suite.profiles["quick"].train.total_env_steps == 4000  # what the scale leaves is shared
    _, plain = write_pair(tmp_path)
    assert load_suite(plain).profiles["standard"].train.total_env_steps == 8000


def test_an_unknown_scale_lists_the_scales(tmp_path):
    own = OWN.replace("seeds = [0, 1]", 'seeds = [0, 1]\nscale = "huge"')
    _, path = write_pair(tmp_path, own=own)
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    assert (info.value.path, info.value.key, info.value.line) == (str(path), "suite.scale", line_of(own, "huge"))
    assert "large" in info.value.message


def expect_shared_error(tmp_path: Path, shared: str, key: str, fragment: str, message: str) -> None:
    shared_path, path = write_pair(tmp_path, shared=shared)
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    err = info.value
    assert (err.path, err.key, err.line) == (str(shared_path), key, line_of(shared, fragment)), str(err)
    assert message in err.message and str(err).startswith(f"{shared_path}:{err.line}: {key}: ")


def test_an_unknown_key_in_the_shared_file_names_that_file_and_line(tmp_path):
    shared = SHARED.replace("gamma = 0.95", "gamma = 0.95\ngammma = 0.9")
    expect_shared_error(tmp_path, shared, "learner.gammma", "gammma", "unknown key")


def test_a_bad_value_in_the_shared_file_names_that_file_and_line(tmp_path):
    shared = SHARED.replace("total_env_steps = 4000\n", "total_env_steps = 0\n")
    expect_shared_error(tmp_path, shared, "profiles.quick.total_env_steps", "total_env_steps = 0", "must be >= 1")
    shared = SHARED + "\n[scale.large.learner]\nlr = -1.0\n"
    shared_path, path = write_pair(tmp_path, shared=shared,
                                   own=OWN.replace("seeds = [0, 1]", 'seeds = [0, 1]\nscale = "large"'))
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    assert (info.value.path, info.value.key, info.value.line) == (str(shared_path), "scale.large.learner.lr",
                                                                  line_of(shared, "lr = -1.0"))


def test_the_shared_file_holds_shared_tables_only(tmp_path):
    expect_shared_error(tmp_path, SHARED + "\n[methods.greedy]\n", "methods", "[methods.greedy]", "not shared")
    expect_shared_error(tmp_path, SHARED + "\n[scale.large.suite]\nseeds = [1]\n", "scale.large.suite",
                        "[scale.large.suite]", "unknown key")


def test_the_shared_file_is_neither_listed_nor_loaded_as_a_suite(tmp_path):
    shared_path, path = write_pair(tmp_path)
    assert available_suites([tmp_path]) == {"mine": path}
    assert "_shared" not in available_suites([SUITES])
    with pytest.raises(SuiteError, match="not a suite"):
        load_suite(shared_path)
    with pytest.raises(UnknownNameError):
        find_suite("_shared", [tmp_path])


def test_cli_list_shows_no_shared_suite():
    proc = subprocess.run([sys.executable, "-m", "hrgl_bench.cli", "list"], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert proc.returncode == 0 and "urban-lambda" in proc.stdout and "_shared" not in proc.stdout
    assert "INVALID" not in proc.stdout


# --- the key-line scanner -------------------------------------------------------------------------------------


def test_key_lines_handles_dotted_quoted_inline_and_multiline():
    text = textwrap.dedent('''\
        [a]
        x = 1
        "q.k" = 2
        b.c = 3
        s = """
        fake = 1
        """
        [a.t]
        arr = [
          1,
        ]
        inl = { y = { z = 1 } }
        nested = [
          [1, 2],
          "a = b",
        ]
        after = 1
        ''')
    keys = KeyLines(text)
    assert keys.line_of("a.x") == 2
    assert keys.line_of("a.q.k") == 3  # the quoted "q.k" is one key, recorded under its dotted path
    assert keys.line_of("a.b.c") == 4
    assert "a.fake" not in keys.lines
    assert keys.line_of("a.t.arr[1]") == 9
    assert keys.line_of("a.t.inl.y.z") == 12
    assert keys.line_of("nowhere") is None
    assert keys.line_of("a.t.after") == 17
    assert "1, 2" not in keys.lines and "a.t.a" not in keys.lines


def test_the_readmes_custom_suite_snippet_runs_as_printed(tmp_path):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("```toml\n# suites/my_uavsim.toml")
    snippet = text[start + len("```toml\n"):text.index("```", start + 8)]
    # The snippet's place: a suites/ folder with the shared file beside it and docs/ one level up.
    (tmp_path / "suites").mkdir()
    (tmp_path / "suites" / "_shared.toml").write_text((SUITES / "_shared.toml").read_text())
    (tmp_path / "docs").symlink_to(ROOT / "docs")
    path = tmp_path / "suites" / "my_uavsim.toml"
    path.write_text(snippet)
    with pytest.warns(MapImportWarning, match="dropped 17 target pixel"):  # uavSim's rule, as the README says
        suite = load_suite(path)
    assert set(suite.methods) == {"hrl", "greedy"} and suite.task.line_of_sight == "uavsim"
    assert suite.task.battery_range == (50, 150)
    jobs = suite.jobs("smoke")
    assert {j.base for j in jobs} == {"hrl", "greedy"}
    proc = subprocess.run([sys.executable, "-m", "hrgl_bench.cli", "run", "--suite", str(path), "--profile", "smoke",
                           "--seeds", "1", "--methods", "greedy", "--run", str(tmp_path / "run"), "--quiet"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "| Greedy frontier" in proc.stdout
