"""CLI faults (issue 16 items 3-5): no command destroys its input, no silent all-clear, named errors.

Every case asserts the exit code, the named option/field/value in the one-line
message, that the input is unchanged byte for byte and that no (partial) output
was left behind.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from hems_vibration import bagio
from hems_vibration.cli import main
from hems_vibration.errors import InputError
from hems_vibration.signal_block import Block, split_record

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "config" / "nodes" / "demo.yaml"
STUDY = ROOT / "config" / "cabin" / "demo_cabin.yaml"
FS = 1000.0


# ------------------------------------------------------------------ helpers
def csv_file(path: Path, seconds: float = 3.0, fs: float = FS, header: str = "time,z", prefix: bytes = b"") -> Path:
    t = np.arange(int(seconds * fs)) / fs
    z = 0.4 * np.sin(2 * np.pi * 6.0 * t) + 0.05 * np.cos(2 * np.pi * 31.0 * t)
    rows = "\n".join(f"{a:.6f},{b:.9f}" for a, b in zip(t, z))
    path.write_bytes(prefix + (header + "\n" + rows + "\n").encode())
    return path


def strut_bag(path: Path, blocks: list[Block] | None = None) -> Path:
    if blocks is None:
        x = 1e-5 * np.sin(2 * np.pi * 25.0 * np.arange(1000) / FS)[:, None] * np.ones((1, 4))
        blocks = split_record(x, [f"strut{i}:elongation" for i in range(1, 5)], ["m"] * 4, FS, 250)
    bagio.write_blocks(path, "/hems/strut_elongation", blocks)
    return path


def snapshot(path: Path) -> dict[str, bytes]:
    """Every file under ``path`` (or the file itself) -> its bytes."""
    if path.is_file():
        return {path.name: path.read_bytes()}
    return {str(f.relative_to(path)): f.read_bytes() for f in sorted(path.rglob("*")) if f.is_file()}


def listing(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


def error_line(capsys, argv: list[str], code: int = 2) -> str:
    """Run the CLI in-process; the exit code must be ``code`` and stderr exactly one line, no result printed."""
    assert main(argv) == code
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert "Traceback" not in cap.err
    assert cap.out == "", cap.out  # validate first, then print
    return lines[0]


# ------------------------------------------------------------------ 3. outputs never destroy inputs
def test_rate_json_onto_its_csv_is_refused_and_the_csv_kept(tmp_path, capsys):
    src = csv_file(tmp_path / "x.csv")
    before = src.read_bytes()
    line = error_line(capsys, ["rate", str(src), "--json", str(src)])
    assert "--json" in line and "x.csv" in line and "overwrite the input" in line
    link = tmp_path / "link.json"
    link.symlink_to(src)  # the same file under another name
    line = error_line(capsys, ["rate", str(src), "--png", str(link)])
    assert "--png" in line and "link.json" in line
    assert src.read_bytes() == before
    assert listing(tmp_path) == ["link.json", "x.csv"]


def test_replay_and_graph_json_onto_the_bag_are_refused(tmp_path, capsys):
    bag = strut_bag(tmp_path / "flight.mcap")
    before = snapshot(bag)
    for argv in (["replay", str(bag), "--config", str(PARAMS), "--json", str(bag), "--no-progress"],
                 ["graph", "--bag", str(bag), "--config", str(PARAMS), "--json", str(bag)]):
        line = error_line(capsys, argv)
        assert "--json" in line and "overwrite the input BAG" in line and str(bag) in line
    # an output inside the bag directory, and the bag given by its storage file
    inside = bag / "result.json"
    line = error_line(capsys, ["replay", str(bag), "--config", str(PARAMS), "--json", str(inside)])
    assert "inside the input BAG" in line and "result.json" in line
    storage = next(bag.glob("*.mcap"))
    line = error_line(capsys, ["replay", str(storage), "--config", str(PARAMS), "--json", str(bag / "metadata.yaml")])
    assert "--json" in line and "metadata.yaml" in line
    line = error_line(capsys, ["graph", "--bag", str(bag), "--config", str(PARAMS), "--record-dir", str(bag)])
    assert "--record-dir" in line and "input BAG" in line
    assert snapshot(bag) == before


def test_rank_and_import_outputs_onto_inputs_are_refused(tmp_path, capsys):
    study = tmp_path / "study.yaml"
    study.write_bytes(STUDY.read_bytes())
    before = study.read_bytes()
    line = error_line(capsys, ["rank", "--config", str(study), "--csv", str(study)])
    assert "--csv" in line and "study.yaml" in line and "overwrite the input --config" in line
    line = error_line(capsys, ["rank", "--config", str(study), "--json", str(tmp_path / "a.json"),
                               "--csv", str(tmp_path / "a.json")])
    assert "the same file" in line
    assert study.read_bytes() == before
    src = csv_file(tmp_path / "rec.csv", header="time,3L.z:acc")
    line = error_line(capsys, ["import", str(src), "-o", str(src)])
    assert "-o" in line and "rec.csv" in line
    assert listing(tmp_path) == ["rec.csv", "study.yaml"]


def test_missing_output_directory_and_directory_as_file_are_named(tmp_path, capsys):
    src = csv_file(tmp_path / "x.csv")
    line = error_line(capsys, ["rate", str(src), "--json", str(tmp_path / "no" / "r.json")])
    assert "--json" in line and str(tmp_path / "no") in line and "does not exist" in line
    line = error_line(capsys, ["rate", str(src), "--json", str(tmp_path)])
    assert "--json" in line and "is a directory" in line
    bag = strut_bag(tmp_path / "b.mcap")
    line = error_line(capsys, ["replay", str(bag), "--config", str(PARAMS), "--json", str(tmp_path / "no" / "r.json")])
    assert "--json" in line and "does not exist" in line
    assert not (tmp_path / "no").exists()  # never created behind the user's back
    line = error_line(capsys, ["weightings", "--png", str(tmp_path / "no" / "w.png")])
    assert "--png" in line and "does not exist" in line


def test_outputs_are_written_whole_or_not_at_all(tmp_path):
    from hems_vibration.commands.outputs import atomic_file, atomic_files_in

    out = tmp_path / "r.json"
    out.write_text("old result\n")
    with pytest.raises(RuntimeError, match="died"):
        with atomic_file(out, "--json") as tmp:
            tmp.write_text('{"half": ')
            raise RuntimeError("died while writing")
    assert out.read_text() == "old result\n" and listing(tmp_path) == ["r.json"]
    with atomic_file(out, "--json") as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".json" and not tmp.exists()
        tmp.write_text("new\n")
        assert out.read_text() == "old result\n"  # nothing visible before the rename
    assert out.read_text() == "new\n" and listing(tmp_path) == ["r.json"]
    # a directory output the README says is created: created; its files appear only when all are written
    figs = tmp_path / "figs" / "deep"
    with pytest.raises(RuntimeError):
        with atomic_files_in(figs, "--png-dir", create=True) as stage:
            (stage / "a.png").write_bytes(b"a")
            raise RuntimeError("second figure failed")
    assert listing(figs) == []
    with atomic_files_in(figs, "--png-dir", create=True) as stage:
        (stage / "a.png").write_bytes(b"a")
        (stage / "b.png").write_bytes(b"b")
    assert listing(figs) == ["a.png", "b.png"]


def test_a_failed_rate_leaves_no_output(tmp_path, capsys):
    src = csv_file(tmp_path / "x.csv", seconds=2.0)
    out = tmp_path / "r.json"
    line = error_line(capsys, ["rate", str(src), "--settle", "100", "--json", str(out)])
    assert "--settle 100" in line and "2000 samples" in line
    assert listing(tmp_path) == ["x.csv"]


# ------------------------------------------------------------------ 4. no silent all-clear
def test_replay_of_a_topic_without_messages_is_an_error(tmp_path, capsys):
    bag = tmp_path / "empty"
    with bagio.open_writer(bag) as w:
        bagio.add_signal_connection(w, "/hems/strut_elongation")
    out = tmp_path / "r.json"
    line = error_line(capsys, ["replay", str(bag), "--config", str(PARAMS), "--json", str(out), "--no-progress"])
    assert str(bag) in line and "'/hems/strut_elongation'" in line and "no messages" in line
    assert not out.exists()


@pytest.mark.parametrize("typo, right", [("block_sec", "block_s"), ("sourc", "source")])
def test_misspelt_params_key_names_key_file_and_closest(tmp_path, capsys, typo, right):
    text = PARAMS.read_text().replace(f"    {right}:", f"    {typo}:", 1)
    assert typo in text
    params = tmp_path / "params.yaml"
    params.write_text(text)
    bag = strut_bag(tmp_path / "b.mcap")
    line = error_line(capsys, ["replay", str(bag), "--config", str(params), "--no-progress"])
    assert str(params) in line and repr(typo) in line and f"did you mean {right!r}" in line


def test_misspelt_node_section_and_study_key(tmp_path, capsys):
    params = tmp_path / "params.yaml"
    params.write_text(PARAMS.read_text().replace("\n/**/rater:", "\n/**/ratr:"))
    line = error_line(capsys, ["replay", str(strut_bag(tmp_path / "b.mcap")), "--config", str(params)])
    assert str(params) in line and "'/**/ratr'" in line and "did you mean '/**/rater'" in line
    study = tmp_path / "study.yaml"
    study.write_text(STUDY.read_text().replace("\nconditions:", "\nconditons:"))
    line = error_line(capsys, ["rank", "--config", str(study), "--executor", "serial", "--quiet"])
    assert str(study) in line and "'conditons'" in line and "did you mean 'conditions'" in line


def test_live_view_section_of_a_params_file_is_checked_like_the_others(tmp_path):
    from hems_vibration.nodes.params import check_params_file

    good = tmp_path / "lv.yaml"
    good.write_text("/**/live_view:\n  ros__parameters:\n    port: 0\n    queue_size: 100\n")
    check_params_file(good)
    bad = tmp_path / "lv_bad.yaml"
    bad.write_text("/**/live_view:\n  ros__parameters:\n    prot: 0\n")
    with pytest.raises(InputError, match=r"lv_bad.yaml: section '/\*\*/live_view': unknown parameter 'prot' "
                                         r"\(did you mean 'port'\?\)"):
        check_params_file(bad)


def test_bom_is_not_part_of_the_time_column(tmp_path, capsys):
    plain, bom = csv_file(tmp_path / "plain.csv"), csv_file(tmp_path / "bom.csv", prefix=b"\xef\xbb\xbf")
    docs = []
    for src in (plain, bom):
        out = tmp_path / f"{src.stem}.json"
        assert main(["rate", str(src), "--json", str(out)]) == 0
        docs.append(json.loads(out.read_text()))
    capsys.readouterr()
    assert [c["channel"] for c in docs[1]["channels"]] == ["z"]  # not '\ufefftime' rated as a channel
    assert docs[1]["sample_rate_hz"] == pytest.approx(FS, rel=1e-12)
    assert docs[1]["channels"][0]["aw"] == docs[0]["channels"][0]["aw"]


def test_sample_rate_contradicting_the_time_column(tmp_path, capsys):
    src = csv_file(tmp_path / "x.csv")
    line = error_line(capsys, ["rate", str(src), "--sample-rate", "500"])
    assert "--sample-rate 500 Hz" in line and "'time'" in line and "1000 Hz" in line and "--force-sample-rate" in line
    out = tmp_path / "forced.json"
    assert main(["rate", str(src), "--sample-rate", "500", "--force-sample-rate", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["sample_rate_hz"] == 500.0
    assert main(["rate", str(src), "--sample-rate", "1000"]) == 0  # agreeing: fine
    capsys.readouterr()


def test_yaml_exponent_without_dot_is_a_number(tmp_path):
    from hems_vibration.pipeline import config_from_params_file
    from hems_vibration.yamlio import safe_load

    assert safe_load("a: 1e30\nb: 1.5e3\nc: -2E+5\nd: '1e30'\ne: 12\nf: 1e") == {
        "a": 1e30, "b": 1500.0, "c": -2e5, "d": "1e30", "e": 12, "f": "1e"}
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    source: model\n    duration_s: 2e1\n    tow_kg: 65e2\n")
    cfg = config_from_params_file(params)
    assert cfg.duration_s == 20.0 and cfg.tow_kg == 6500.0


@pytest.mark.parametrize("change", ["sample_rate_hz", "channels"])
def test_mid_stream_change_names_bag_topic_and_block(tmp_path, change):
    x = np.zeros((1000, 2))
    blocks = split_record(x, ["a:acc", "b:acc"], ["m/s^2"] * 2, FS, 250)
    b3 = blocks[3]  # the last: bag order is stamp order, and a 500 Hz block's stamp stays the last
    if change == "sample_rate_hz":
        blocks[3] = Block(b3.data, b3.channels, b3.units, 500.0, b3.first_sample_index, b3.sequence)
    else:
        blocks[3] = Block(b3.data, ("a:acc", "c:acc"), b3.units, FS, b3.first_sample_index, b3.sequence)
    bag = tmp_path / "changed"
    bagio.write_blocks(bag, "/hems/floor_accel", blocks)
    with pytest.raises(InputError) as exc:
        list(bagio.read_blocks(bag, "/hems/floor_accel"))
    msg = str(exc.value)
    assert str(bag) in msg and "'/hems/floor_accel'" in msg and "block 3 (sequence 3)" in msg
    assert ("500.0" in msg) if change == "sample_rate_hz" else ("'c:acc'" in msg)


def test_later_p_beats_the_params_file_node_section(tmp_path, monkeypatch):
    from hems_vibration.nodes.params import NODE_PARAMS, declare, later_command_line_values

    params = tmp_path / "p.yaml"
    params.write_text(PARAMS.read_text())  # its layout_advisor section sets record_dir: ""
    after = ["x", "--ros-args", "--params-file", str(params), "-p", "record_dir:=out", "-p", "split_bytes:=7"]
    before = ["x", "--ros-args", "-p", "record_dir:=out", "--params-file", str(params)]
    assert later_command_line_values(after, "layout_advisor", "/layout_advisor") == {"record_dir": "out",
                                                                                     "split_bytes": 7}
    assert later_command_line_values(before, "layout_advisor", "/layout_advisor") == {}
    # and through rclpy itself, which on its own lets the file's node section win
    import rclpy
    from rclpy.context import Context

    for argv, want in ((after, "out"), (before, "")):
        monkeypatch.setattr(sys, "argv", argv)
        ctx = Context()
        rclpy.init(args=argv, context=ctx)
        try:
            node = rclpy.create_node("layout_advisor", context=ctx)
            try:
                got = declare(node, NODE_PARAMS["layout_advisor"])
            finally:
                node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
        assert got["record_dir"] == want
    # a node executable's --params-file with a misspelt key fails at declaration, naming it
    bad = tmp_path / "bad.yaml"
    bad.write_text(PARAMS.read_text().replace("    split_bytes:", "    split_byte:"))
    argv = ["x", "--ros-args", "--params-file", str(bad)]
    monkeypatch.setattr(sys, "argv", argv)
    ctx = Context()
    rclpy.init(args=argv, context=ctx)
    try:
        node = rclpy.create_node("layout_advisor", context=ctx)
        try:
            with pytest.raises(InputError, match="split_byte.*did you mean 'split_bytes'"):
                declare(node, NODE_PARAMS["layout_advisor"])
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


# ------------------------------------------------------------------ 5. named errors everywhere
@pytest.mark.parametrize("args, fragments", [
    (["--sample-rate", "1e9"], ["--sample-rate 1e+09 Hz", "too high"]),
    (["--settle", "nan"], ["--settle", "nan"]),
    (["--settle", "100"], ["--settle 100 s", "3000 samples"]),
    (["--delimiter", ";;"], ["--delimiter", "';;'"]),
    (["--max-jitter", "-1"], ["--max-jitter", "-1"]),
])
def test_rate_option_errors_are_one_line(tmp_path, capsys, args, fragments):
    src = csv_file(tmp_path / "x.csv")
    line = error_line(capsys, ["rate", str(src), *args, "--json", str(tmp_path / "r.json")])
    for f in fragments:
        assert f in line, (f, line)
    assert listing(tmp_path) == ["x.csv"]


def test_rate_huge_value_names_line_column_value(tmp_path, capsys):
    src = csv_file(tmp_path / "x.csv")
    lines = src.read_text().splitlines()
    lines[41] = lines[41].split(",")[0] + ",1e308"
    src.write_text("\n".join(lines) + "\n")
    line = error_line(capsys, ["rate", str(src)])
    assert "line 42" in line and "column 'z'" in line and "1e+308" in line


def test_unexpected_error_is_one_line_with_traceback_only_under_debug(monkeypatch, capsys):
    from hems_vibration.commands import weightings

    def boom(args):
        raise ZeroDivisionError("deep inside\nsecond line")

    monkeypatch.setattr(weightings, "run", boom)
    line = error_line(capsys, ["weightings"], code=1)
    assert "unexpected error: ZeroDivisionError: deep inside second line" in line and "--debug" in line
    for argv in (["--debug", "weightings"], ["weightings", "--debug"]):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert "Traceback" in err and "ZeroDivisionError" in err


def test_graph_failing_unexpectedly_leaves_its_log_marked_incomplete(tmp_path, monkeypatch, capsys):
    """An exception out of the executor (e.g. samples of 1e200 overflowing a filter) after the logger
    closed its bag: the bag is renamed ``.incomplete``, the run exits 1 with one line."""
    import hems_vibration.nodes.common as common
    import hems_vibration.nodes.layout_advisor as la
    import hems_vibration.nodes.rater as ra
    import hems_vibration.nodes.subject as su
    import hems_vibration.nodes.vehicle as ve

    bag = tmp_path / "rec" / "hems_graph_x"
    bag.mkdir(parents=True)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")

    class Node:
        def __init__(self, *a, **kw):
            # the real renaming (GraphLogger.mark_incomplete) over a logger that closed ``bag``
            from hems_vibration.nodes.graph_logger import GraphLogger

            self.logger = type("L", (), {"bag_paths": [bag], "close": lambda _self: [bag],
                                         "mark_incomplete": GraphLogger.mark_incomplete})()

    for mod, name in ((ve, "VehicleNode"), (la, "LayoutAdvisorNode"), (ra, "RaterNode"), (su, "SubjectNode")):
        monkeypatch.setattr(mod, name, Node)

    def run_nodes(make, args, until_finished=None, **kw):
        make()
        raise FloatingPointError("overflow in a callback")

    monkeypatch.setattr(common, "run_nodes", run_nodes)
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    source: model\n    duration_s: 1.0\n")
    assert main(["graph", "--config", str(params), "--record-dir", str(tmp_path / "rec")]) == 1
    err = capsys.readouterr().err
    assert "unexpected error: FloatingPointError: overflow in a callback" in err and "Traceback" not in err
    assert listing(tmp_path / "rec") == ["hems_graph_x.incomplete"]


# ------------------------------------------------------------------ 7. rate streams large files
def test_chunked_reader_and_rating_equal_the_whole_record(tmp_path, monkeypatch):
    from hems_vibration.commands import rate
    from hems_vibration.rating_stream import rate_record
    from hems_vibration.recordings import csv_text
    from hems_vibration.recordings.read import read_recording
    from hems_vibration.recordings.record import ReadOptions

    src = csv_file(tmp_path / "x.csv", seconds=9.0)
    text = src.read_text().splitlines()
    # blank and comment lines in the data shift the line numbers the errors report
    text[100:100] = ["", "# a note"]
    src.write_text("\n".join(text) + "\n")
    ref = np.loadtxt(src, delimiter=",", skiprows=1, comments="#")
    # several chunks of bytes, one of them holding the skipped lines, lines cut at chunk ends
    monkeypatch.setattr(csv_text, "CHUNK_BYTES", 4000)
    rec = read_recording(src, ReadOptions(channels=("z",)))
    assert np.array_equal(rec.data[0], ref[:, 1])
    assert rec.lines.line(0) == 2 and rec.lines.line(98) == 100 and rec.lines.line(99) == 103
    assert rec.lines.line(8999) == 9003
    assert rec.time_column == "time" and rec.sample_rate_hz == pytest.approx(FS, rel=1e-9)
    whole = rate_record(ref[:, 1:], FS, ["z"], ["Wk"], [1.0], msdv=True, settle_s=0.5)
    for chunk in (777, 4096):
        (got,) = rate.rate_chunked(rec.data, FS, ["z"], ["Wk"], [1.0], settle_s=0.5, chunk=chunk)
        for key in ("aw", "mtvv", "vdv", "msdv", "running_rms", "mtvv_exp", "peak", "a8", "exposure_s"):
            assert getattr(got, key) == pytest.approx(getattr(whole[0], key), rel=1e-12, abs=0), key


def test_time_errors_name_the_right_lines_across_chunks(tmp_path, capsys, monkeypatch):
    from hems_vibration.recordings import csv_text

    monkeypatch.setattr(csv_text, "CHUNK_BYTES", 5000)
    src = csv_file(tmp_path / "x.csv", seconds=2.0)
    lines = src.read_text().splitlines()
    lines[1000] = lines[999]  # data row 999 repeats the time of row 998: line 1001 of the file
    src.write_text("\n".join(lines) + "\n")
    line = error_line(capsys, ["rate", str(src)])
    assert "line 1001" in line and "does not increase" in line
    lines = csv_file(tmp_path / "y.csv", seconds=2.0).read_text().splitlines()
    # a late sample in the second chunk of bytes
    t, z = lines[564].split(",")  # line 565, data row 563
    lines[564] = f"{float(t) + 0.0004:.6f},{z}"
    (tmp_path / "y.csv").write_text("\n".join(lines) + "\n")
    line = error_line(capsys, ["rate", str(tmp_path / "y.csv")])
    assert "not uniform" in line and "lines 564 and 565" in line


def test_readme_command_table_documents_output_rules():
    text = (ROOT / "README.md").read_text()
    assert "--force-sample-rate" in text and "--debug" in text
    assert "created if missing" in text
    assert os.path.isfile(ROOT / "bench" / "rate_memory.py")


def test_import_bom_and_contradicting_sample_rate(tmp_path, capsys):
    src = csv_file(tmp_path / "rec.csv", header="time,3L.z:acc", prefix=b"\xef\xbb\xbf")
    before = src.read_bytes()
    line = error_line(capsys, ["import", str(src), "-o", str(tmp_path / "bag"), "--sample-rate", "500"])
    assert "rec.csv" in line and "1000 Hz" in line and "500 Hz" in line and "--force-sample-rate" in line
    assert listing(tmp_path) == ["rec.csv"]
    assert main(["import", str(src), "-o", str(tmp_path / "bag"), "--units", "m/s^2"]) == 0
    assert "channels: 3L.z:acc" in capsys.readouterr().out  # the BOM did not turn time into a channel
    b = next(bagio.read_blocks(tmp_path / "bag"))
    assert b.sample_rate_hz == FS and b.channels == ("3L.z:acc",)
    assert main(["import", str(src), "-o", str(tmp_path / "forced"), "--units", "m/s^2", "--sample-rate", "500",
                 "--force-sample-rate"]) == 0
    assert next(bagio.read_blocks(tmp_path / "forced")).sample_rate_hz == 500.0
    assert src.read_bytes() == before


def test_absurd_samples_in_a_bag_or_recording_are_named(tmp_path, capsys):
    """Samples of 1e200 (corrupt or a wrong unit) would overflow the simulation and ratings into NaN."""
    x = 1e-5 * np.ones((1000, 4))
    x[600, 2] = 1e200
    blocks = split_record(x, [f"strut{i}:elongation" for i in range(1, 5)], ["m"] * 4, FS, 250)
    bag = strut_bag(tmp_path / "huge", blocks)
    out = tmp_path / "r.json"
    line = error_line(capsys, ["replay", str(bag), "--config", str(PARAMS), "--json", str(out), "--no-progress"])
    assert str(bag) in line and "block 2 (sequence 2)" in line and "'strut3:elongation'" in line and "1e+200" in line
    assert not out.exists()
    src = csv_file(tmp_path / "rec.csv", header="time,3L.z:acc")
    lines = src.read_text().splitlines()
    lines[10] = lines[10].split(",")[0] + ",-1e200"
    src.write_text("\n".join(lines) + "\n")
    line = error_line(capsys, ["import", str(src), "-o", str(tmp_path / "b2"), "--units", "m/s^2"])
    assert "rec.csv" in line and "line 11" in line and "-1e+200" in line
    assert not (tmp_path / "b2").exists()


def test_a_reader_that_went_away_ends_the_command_quietly_with_sigpipe_status():
    # `hems-vibration weightings | head -1`: the read end is closed before the table is written
    import subprocess

    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run([sys.executable, "-m", "hems_vibration.cli", "weightings"], stdout=w,
                              stderr=subprocess.PIPE, text=True, timeout=300)
    finally:
        os.close(w)
    assert proc.returncode == 141, proc.stderr
    assert proc.stderr == ""
