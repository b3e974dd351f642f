"""One meaning per flag name across the commands; the earlier spellings still work, hidden,
with a deprecation line."""

from __future__ import annotations

import click
import pytest
from click.testing import CliRunner

import smokeclean
from smokeclean.cli import cli

from conftest import box_tunnel_scan


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _commands(group, prefix=()):
    for name, command in group.commands.items():
        if isinstance(command, click.Group):
            yield from _commands(command, (*prefix, name))
        else:
            yield (*prefix, name), command


def _options(command) -> dict[str, click.Option]:
    return {opt: param for param in command.params if isinstance(param, click.Option)
            for opt in param.opts}


COMMANDS = dict(_commands(cli))
TABLE_COMMANDS = {("eval",), ("apf",)}


def test_o_is_where_the_clouds_go_and_tables_go_to_table():
    for path, command in COMMANDS.items():
        options = _options(command)
        if path in TABLE_COMMANDS:
            assert options["--table"].metavar == "FILE" and "--table-format" in options
            assert options["-o"].hidden  # the earlier spelling of --table
        elif "-o" in options:
            assert "--out" in options["-o"].opts and not options["-o"].hidden, path


def test_no_visible_option_has_two_meanings():
    """A visible --format is gone: inputs, outputs and tables each have their own name."""
    for path, command in COMMANDS.items():
        options = _options(command)
        for name in ("--format", "--output", "--plot", "--histograms"):
            assert name not in options or options[name].hidden, (path, name)
        help_text = invoke(*path, "--help").stdout
        assert "--format " not in help_text and "--output " not in help_text, path


@pytest.mark.parametrize("old,new", [(["--format", "csv"], ["--table-format", "csv"]),
                                     (["-o", "T"], ["--table", "T"])])
def test_eval_takes_its_earlier_spellings_with_a_line(tmp_path, old, new):
    scan = tmp_path / "scan.pcd"
    smokeclean.save(box_tunnel_scan(beams=16, columns=256), scan)
    swap = {"T": str(tmp_path / "t.txt")}
    before = invoke("eval", scan, "--methods", "ror", *[swap.get(a, a) for a in old])
    now = invoke("eval", scan, "--methods", "ror", *[swap.get(a, a) for a in new])
    assert before.exit_code == now.exit_code == 0, before.output + now.output
    assert f"is deprecated; use {new[0]}" in before.stderr and "deprecated" not in now.stderr
    if old[0] == "--format":  # the same CSV header (the times differ)
        assert before.stdout.splitlines()[0] == now.stdout.splitlines()[0]
        assert now.stdout.startswith("file,")
    else:
        assert (tmp_path / "t.txt").read_text().startswith("Pooled over 1 file")
    both = invoke("eval", scan, "--methods", "ror", *[swap.get(a, a) for a in old + new])
    assert both.exit_code == 2 and "former name" in both.stderr


def test_sim_out_and_its_earlier_output(tmp_path):
    now = invoke("sim", "scan", "--sensor", "vlp16", "-o", tmp_path / "a.pcd")
    before = invoke("sim", "scan", "--sensor", "vlp16", "--output", tmp_path / "b.pcd")
    assert now.exit_code == before.exit_code == 0
    assert "--output is deprecated; use --out" in before.stderr
    assert (tmp_path / "a.pcd").read_bytes() == (tmp_path / "b.pcd").read_bytes()
    missing = invoke("sim", "scan", "--sensor", "vlp16")
    assert missing.exit_code == 2 and "--out" in missing.stderr


def test_map_output_format_and_its_earlier_format(tmp_path):
    cloud = box_tunnel_scan(beams=16, columns=256)
    smokeclean.save(cloud, tmp_path / "map.pcd")
    now = invoke("map", tmp_path / "map.pcd", "-o", tmp_path / "a", "--output-format", "ply",
                 "-j", "1")
    before = invoke("map", tmp_path / "map.pcd", "-o", tmp_path / "b", "--format", "ply",
                    "-j", "1")
    assert now.exit_code == before.exit_code == 0, now.output + before.output
    assert (tmp_path / "a" / "map.clean.ply").is_file() and (tmp_path / "b" / "map.clean.ply"
                                                             ).is_file()
    assert "--format is deprecated; use --output-format" in before.stderr
