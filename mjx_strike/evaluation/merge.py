"""Join the results files of one evaluation split over machines (``evaluate.py --shard I/N``)
into the results file one run of the whole scene set gives.

    python -m mjx_strike.evaluation.merge part0.json part1.json --json results.json

The parts must be the N shards of one command's scene set: the same settings, replicas and
frameworks, the same commit and input files (policies, scenes) by their SHA-256, each shard once
and none interrupted. Episodes do not depend on where they ran (a replica's perturbation comes
from its scene's name), so the joined summary is that of one run over the whole set; the wall
clock is the sum of the parts', and each part's machine and time stay in the notes.
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from pathlib import Path

from mjx_strike.evaluation import records

EXIT_USAGE = 2


class MergeError(ValueError):
    """Parts that are not the shards of one evaluation."""


def _same(parts: list[tuple[Path, records.EvaluationResults]], what: str, value_of) -> None:
    first_path, first = parts[0]
    for path, part in parts[1:]:
        if value_of(part) != value_of(first):
            raise MergeError(f"{path} and {first_path} differ in {what}: not shards of one evaluation")


def _input_files(part: records.EvaluationResults) -> tuple:
    return tuple(sorted((item.role, item.sha256) for item in part.provenance.inputs))


def merge(parts: list[tuple[Path, records.EvaluationResults]], command: str) -> records.EvaluationResults:
    """The results of the whole scene set from its shards ``parts`` ((path, results) each, any
    order); MergeError naming the first part that does not fit."""
    from mjx_strike import provenance
    from mjx_strike.evaluation import frameworks as registry
    from mjx_strike.evaluation import runner

    if not parts:
        raise MergeError("no results files to merge")
    for path, part in parts:
        if part.shard is None:
            raise MergeError(f"{path} holds a whole scene set, not a shard (evaluate.py --shard I/N)")
        if part.partial:
            raise MergeError(f"{path} is an interrupted run's partial results: finish it with --resume first")
        if part.provenance is None:
            raise MergeError(f"{path} has no provenance, so its code and inputs cannot be checked")
    _same(parts, "their shard count or scene set size", lambda part: (part.shard.count, part.shard.set_size))
    _same(parts, "settings", lambda part: records.to_json(part.settings))
    _same(parts, "replicas", lambda part: part.num_replicas)
    _same(parts, "frameworks", lambda part: [summary.framework for summary in part.frameworks])
    _same(parts, "commit", lambda part: (part.provenance.commit, part.provenance.dirty))
    _same(parts, "input files (policies, scenes)", _input_files)
    count = parts[0][1].shard.count
    by_index = {}
    for path, part in parts:
        if part.shard.index in by_index:
            raise MergeError(f"{path} and {by_index[part.shard.index][0]} are both shard {part.shard.index}/{count}")
        by_index[part.shard.index] = (path, part)
    missing = sorted(set(range(count)) - set(by_index))
    if missing:
        raise MergeError(f"shard(s) {', '.join(f'{i}/{count}' for i in missing)} missing")
    set_size = parts[0][1].shard.set_size
    scenes = [None] * set_size
    for path, part in by_index.values():
        positions = part.shard.positions()
        if len(positions) != len(part.scenes):
            raise MergeError(f"{path} holds {len(part.scenes)} scenes where its shard has {len(positions)}")
        for position, scene in zip(positions, part.scenes):
            scenes[position] = scene
    first = parts[0][1]
    order = [framework.name for framework in registry.in_order(s.framework for s in first.frameworks)]
    # In one run's order: by scene position in the set, then replica.
    position = {scene.name: index for index, scene in enumerate(scenes)}
    episodes = sorted((episode for _, part in parts for episode in part.episodes()),
                      key=lambda episode: (position[episode.name], episode.replica))
    joined = runner.summarize_run(scenes, order, episodes, first.settings, first.num_replicas,
                                  processes=sum(part.processes for _, part in parts), began=0.0, partial=False)
    shards = [by_index[index] for index in range(count)]
    notes = [note for _, part in shards for note in part.notes]
    for index, (path, part) in enumerate(shards):
        machine = part.provenance.machine
        notes.append(f"shard {index}/{count} ({path.name}): {len(part.scenes)} scenes on {machine.cpu} "
                     f"({part.processes} processes) in {part.wall_clock_s:.1f} s")
    inputs = first.provenance.inputs + tuple(provenance.input_file(f"shard {index}/{count}", path)
                                             for index, (path, _) in enumerate(shards))
    stamp = provenance.stamp(command, inputs, (first.provenance.commit, first.provenance.dirty))
    return dataclasses.replace(joined, wall_clock_s=sum(part.wall_clock_s for _, part in parts),
                               notes=tuple(dict.fromkeys(notes)), provenance=stamp)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mjx_strike.evaluation.merge", description=__doc__.split("\n\n")[0])
    parser.add_argument("parts", nargs="+", type=Path, metavar="PART", help="the shards' results files")
    parser.add_argument("--json", type=Path, required=True, help="the joined results file (its figure beside it)")
    args = parser.parse_args(argv)
    from mjx_strike.files import check_outputs
    from mjx_strike.outputs import ResultFiles, write_results

    try:
        parts = [(path, records.load_results(path)) for path in args.parts]
        files = ResultFiles.beside(args.json)
        check_outputs(files.all())
        command = " ".join(["python -m mjx_strike.evaluation.merge", *map(shlex.quote, sys.argv[1:] if argv is None
                                                                            else argv)])
        results = merge(parts, command)
    except ValueError as error:  # RecordError, MergeError and OutputError among them
        print(f"merge: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    written = write_results(files, results)
    print(f"joined {len(parts)} shards: {len(results.scenes)} scenes x {results.num_replicas} replicas; wrote "
          + ", ".join(map(str, written)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
