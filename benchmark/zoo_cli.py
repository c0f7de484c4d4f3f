"""``bench zoo list`` and ``bench zoo card DIR``: the model zoo's policies and their cards.

A zoo entry is made in two steps, both by code: ``bench export RUN -o assets/policies/NAME``
(the policy files), then ``bench zoo card assets/policies/NAME --training FACTS.json`` (the
evaluations, ``card.json`` and ``MODEL_CARD.md``; :mod:`quadmimic.reports.model_card`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _list(args: argparse.Namespace) -> int:
    from quadmimic.assets.policies import zoo_dir, zoo_names
    from quadmimic.reports.model_card import read_card, summary_line

    entries = []
    for name in zoo_names():
        card = read_card(zoo_dir(name))
        entries.append((name, card))
    if args.json:
        print(json.dumps({name: card["policy"] for name, card in entries}))
        return 0
    for name, card in entries:
        p = card["policy"]
        steps = f"{p['env_steps']:,} env steps"
        print(f"zoo:{name}  ({p['recipe']} recipe, {steps} on {p['train_clips']})")
        print(f"  it {summary_line(card)}")
        print(f"  card: {zoo_dir(name) / 'MODEL_CARD.md'}")
    return 0


def _card(args: argparse.Namespace) -> int:
    from quadmimic.agents.policy_spec import POLICY_FILE
    from quadmimic.assets.stored import read_json
    from quadmimic.reports.model_card import (
        TrainingFacts,
        build_card,
        evaluate_card,
        read_card,
        write_card,
    )

    folder = Path(args.folder)
    name = args.name or folder.resolve().name
    if args.training:
        where = args.training
        facts = TrainingFacts.from_dict(read_json(Path(where), "training facts"), where)
    else:  # a card made before keeps its facts; the figures are made again
        where = str(folder / "card.json")
        facts = TrainingFacts.from_dict(read_card(folder).get("training"), where)
    policy = folder / POLICY_FILE
    real = False if args.no_real else None
    card = build_card(name, policy, facts, evaluate_card(policy, real=real))
    data, page = write_card(folder, card)
    print(f"card: {page}\ndata: {data}")
    return 0


def register(sub: argparse._SubParsersAction, perf_sub: argparse._SubParsersAction) -> None:
    zoo = sub.add_parser("zoo", help="the model zoo: shipped policies and their model cards")
    zoo_sub = zoo.add_subparsers(dest="zoo_command", required=True)
    ls = zoo_sub.add_parser("list", help="the zoo's policies, each with what its card says")
    ls.add_argument("--json", action="store_true")
    ls.set_defaults(func=_list)
    card = zoo_sub.add_parser(
        "card",
        help="evaluate an exported policy (validation, star, real) and write its model card",
    )
    card.add_argument("folder", help="a `bench export` folder (policy.onnx + policy.json)")
    card.add_argument("--name", help="the zoo name (default: the folder's name)")
    card.add_argument(
        "--training",
        metavar="FILE",
        help="JSON of the training facts: command, wall_s, machine, date, notes (default: "
        "those of the folder's card.json)",
    )
    card.add_argument(
        "--no-real", action="store_true", help="skip the real clips even if their files exist"
    )
    card.set_defaults(func=_card)
