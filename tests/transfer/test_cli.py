"""The transfer command's exit codes and ``run --transfer``."""

import io
import shutil

from hrgl_bench.cli import build_parser
from hrgl_bench.transfer.cli_handlers import run_after_benchmark, transfer_command
from hrgl_bench.transfer.run import TransferOptions


def test_transfer_command_reports_bad_input(tiny_run):
    out, suites = tiny_run
    err = io.StringIO()
    code = transfer_command(TransferOptions(suites=("tiny",), out=out, methods=("hrgl",), workers=0,
                                            suite_dirs=(suites,)), io.StringIO(), err)
    assert code == 2 and "unknown method 'hrgl' for suite 'tiny' (it has: hrl, greedy)" in err.getvalue()
    err = io.StringIO()
    assert transfer_command(TransferOptions(suites=("nosuch",), out=out, workers=0, suite_dirs=(suites,)),
                            io.StringIO(), err) == 2
    assert "unknown suite 'nosuch'" in err.getvalue()
    err = io.StringIO()
    assert transfer_command(TransferOptions(suites=("tiny",), out=out.parent / "empty", workers=0,
                                            suite_dirs=(suites,)), io.StringIO(), err) == 2
    assert "not an hrgl-bench run directory" in err.getvalue()


def test_run_transfer_switch_evaluates_the_finished_run(tiny_run, monkeypatch, tmp_path):
    source, suites = tiny_run
    out = shutil.copytree(source, tmp_path / "run")  # this run's transfer files must not replace the fixture's
    # Without the fixture's transfer (if another test made it first), which this one would otherwise add to.
    shutil.rmtree(out / "transfer", ignore_errors=True)
    monkeypatch.setenv("HRGL_BENCH_SUITES", str(suites))
    args = build_parser().parse_args(["run", "--suite", "tiny", "--profile", "smoke", "--run", str(out), "--workers",
                                      "0", "--transfer", "--transfer-episodes", "1", "--transfer-variants", "none",
                                      "--methods", "greedy"])
    printed, err = io.StringIO(), io.StringIO()
    assert run_after_benchmark(args, printed, err) == 0, err.getvalue()
    assert "### tiny: grid to MuJoCo transfer" in printed.getvalue()
    assert "| Greedy frontier | discrete | 2 |" in printed.getvalue()
    assert "4 evaluations of 1 episodes" in err.getvalue()


def test_transfer_logs_camera_frames_in_its_mcap_showcases_when_asked(tiny_run, monkeypatch, tmp_path, capsys):
    from hrgl_bench.cli import main
    from hrgl_bench.media.mcap_read import read_mcap

    source, suites = tiny_run
    out = shutil.copytree(source, tmp_path / "run")
    monkeypatch.setenv("HRGL_BENCH_SUITES", str(suites))
    common = ["transfer", "--suite", "tiny", "--profile", "smoke", "--run", str(out), "--workers", "0",
              "--episodes", "1", "--variants", "none", "--methods", "greedy", "--width", "64", "--height", "48"]
    assert main([*common, "--mcap-images"]) == 2
    assert "--mcap-images puts camera frames into the MCAP logs: give --mcap too" in capsys.readouterr().err
    assert main([*common, "--mcap", "--mcap-images"]) == 0, capsys.readouterr().err
    contents = read_mcap(out / "transfer" / "mcap" / "tiny_greedy.mcap")
    counts = contents.topic_counts()
    flight = contents.on("/episode/summary")[0].data["metrics"]["flight_time"]
    assert counts["/camera/image"] >= 2 * flight - 1  # 2 frames per simulated second
    assert counts["/uav/pose"] >= 20 * flight  # and the poses at the flight rate


def test_videos_without_the_video_extra_are_refused_before_any_work(tiny_run, monkeypatch):
    import sys

    out, suites = tiny_run
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    err = io.StringIO()
    code = transfer_command(TransferOptions(suites=("tiny",), out=out, workers=0, video=True, suite_dirs=(suites,)),
                            io.StringIO(), err)
    assert code == 2 and err.getvalue().strip() == (
        "hrgl-bench transfer: writing or reading an MP4 needs imageio-ffmpeg, the video extra: "
        "pip install 'hrgl-bench[video]' (or leave --video out)")
