"""`gelloforce study ...`: create studies, enrol and withdraw participants, enter TLX, analyse.

Each sub-verb opens the database given by ``--db`` (default ``$GELLOFORCE_DATABASE_URL``
or ``./data/gelloforce.sqlite3``), migrates it to the current schema first, and maps the
library's typed errors to a clear one-line message (exit code 2).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from gelloforce.app.cli import CommandError
from gelloforce.control.feedback.registry import law_names

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from gelloforce.studies.schemas import ConditionSpec

_EXAMPLES: dict[str, str] = {
    "create": (
        'gelloforce study create door-fp --task door_opening --condition "Controller A=none:0" '
        '--condition "Controller B=fp:0.02" --block-size 4 --seed 12345'
    ),
    "list": "gelloforce study list --db sqlite:///data/gelloforce.sqlite3",
    "enroll": "gelloforce study enroll door-fp --code P01 --consent --age 27 --robot-experience little",
    "withdraw": "gelloforce study withdraw door-fp P01",
    "delete-participant": "gelloforce study delete-participant door-fp P01 --yes",
    "record-tlx": (
        'gelloforce study record-tlx door-fp P01 --condition "Controller A" --mental 55 --physical 40 '
        "--temporal 30 --performance 20 --effort 50 --frustration 25"
    ),
    "analyze": "gelloforce study analyze door-fp --out results/door-fp",
    "export": "gelloforce study export door-fp results/door-fp/tlx_long.csv",
}


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``study`` verb and its sub-verbs to the top-level parser."""
    study = subparsers.add_parser(
        "study",
        help="user studies: conditions, allocation, NASA-TLX, analysis",
        description="Run the blinded two-controller user study (NASA-TLX, Wilcoxon).",
        epilog="examples:\n  " + "\n  ".join(_EXAMPLES.values()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    verbs = study.add_subparsers(dest="study_command", metavar="SUBCOMMAND")

    def show_help(_args: argparse.Namespace) -> int:
        study.print_help()
        return 1

    study.set_defaults(func=show_help)
    for name, (help_text, build, handler) in _VERBS.items():
        parser = verbs.add_parser(
            name,
            help=help_text,
            description=help_text,
            epilog=f"example:\n  {_EXAMPLES[name]}",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        parser.add_argument(
            "--db",
            metavar="URL",
            default=None,
            help="SQLAlchemy URL (default: $GELLOFORCE_DATABASE_URL or ./data/gelloforce.sqlite3)",
        )
        build(parser)
        parser.set_defaults(func=_wrap(handler))


def _wrap(
    handler: Callable[[argparse.Namespace, object], int],
) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        from sqlalchemy.exc import ArgumentError, OperationalError

        from gelloforce.app.web.settings import Settings
        from gelloforce.studies.db import make_engine, session_factory, upgrade_database
        from gelloforce.studies.errors import StudyError

        # The environment is read by the settings, as for `serve`: one database.
        url = str(args.db or Settings().database_url)
        try:
            upgrade_database(url)
            engine = make_engine(url)
            try:
                with session_factory(engine)() as session:
                    return handler(args, session)
            finally:
                engine.dispose()
        except StudyError as exc:
            raise CommandError(str(exc)) from None
        except (ArgumentError, OperationalError) as exc:
            raise CommandError(f"cannot use database {url!r}: {exc}") from None

    return run


# --- create -------------------------------------------------------------------------------


def _build_create(p: argparse.ArgumentParser) -> None:
    from gelloforce.studies.schemas import DEFAULT_PRACTICE_DURATION_S

    p.add_argument("name")
    p.add_argument("--task", required=True, help="task name, e.g. door_opening or nut_assembly")
    p.add_argument(
        "--condition",
        action="append",
        required=True,
        metavar="LABEL=LAW:K_F[:comp]",
        help=f"blind label, feedback law ({'|'.join(law_names())}) and k_f, and ':comp' for "
        "leader compensation (gravity, friction, joint limits); give twice, A first then B",
    )
    proto = p.add_mutually_exclusive_group()
    proto.add_argument("--protocol", default="", help="protocol text")
    proto.add_argument("--protocol-file", type=Path, help="read the protocol text from a file")
    practice = p.add_mutually_exclusive_group()
    practice.add_argument(
        "--practice-s",
        type=float,
        default=None,
        help="practice per condition, seconds, as on the web form "
        f"(default {DEFAULT_PRACTICE_DURATION_S:g})",
    )
    # Older spelling in minutes, kept so existing scripts still run.
    practice.add_argument("--practice-min", type=float, default=None, help=argparse.SUPPRESS)
    p.add_argument(
        "--tlx-timing",
        type=lambda text: text.replace("-", "_"),  # "per-condition" still accepted
        choices=("per_condition", "end"),  # studies.schemas.TLX_TIMINGS (kept cheap)
        default="per_condition",
        help="per_condition (after each condition) or end (default per_condition)",
    )
    p.add_argument(
        "--block-size", type=int, default=4, help="permuted block size, even (default 4)"
    )
    p.add_argument(
        "--seed", type=int, default=None, help="allocation seed (default: drawn and stored)"
    )


def _parse_condition(key: str, text: str) -> ConditionSpec:
    from gelloforce.studies.errors import StudyValidationError
    from gelloforce.studies.schemas import ConditionSpec

    label, sep, rest = text.rpartition("=")
    law, sep2, rest = rest.partition(":")
    k_f, _, flag = rest.partition(":")
    if not (sep and sep2 and label) or flag.strip() not in ("", "comp"):
        raise StudyValidationError(
            f"--condition {text!r}: expected LABEL=LAW:K_F or LABEL=LAW:K_F:comp, "
            'e.g. "Controller B=fp:0.02"'
        )
    try:
        gain = float(k_f)
    except ValueError:
        raise StudyValidationError(f"--condition {text!r}: k_f {k_f!r} is not a number") from None
    return ConditionSpec(
        key=key,
        blind_label=label.strip(),
        feedback_law=law.strip(),
        k_f=gain,
        compensation=flag.strip() == "comp",
    )


def _create(args: argparse.Namespace, session: Session) -> int:
    from gelloforce.app.web.rig_limits import default_limits
    from gelloforce.studies.errors import StudyValidationError
    from gelloforce.studies.schemas import DEFAULT_PRACTICE_DURATION_S, StudySpec
    from gelloforce.studies.service import create_study

    if len(args.condition) != 2:
        raise StudyValidationError(
            f"give --condition exactly twice (A then B), got {len(args.condition)}"
        )
    protocol = (
        args.protocol_file.read_text(encoding="utf-8") if args.protocol_file else args.protocol
    )
    spec = StudySpec(
        name=args.name,
        task=args.task,
        conditions=(
            _parse_condition("A", args.condition[0]),
            _parse_condition("B", args.condition[1]),
        ),
        protocol=protocol,
        practice_duration_s=(
            args.practice_s
            if args.practice_s is not None
            else (
                args.practice_min * 60.0
                if args.practice_min is not None
                else DEFAULT_PRACTICE_DURATION_S
            )
        ),
        tlx_timing=args.tlx_timing,
        block_size=args.block_size,
        allocation_seed=args.seed,
    )
    # The same check the console applies: a condition the rig would refuse never reaches a
    # participant. No control process answers here, so the loop's defaults decide.
    default_limits().check_conditions(spec.conditions)
    study = create_study(session, spec)
    print(f"created study {study.name!r} (id {study.id}), allocation seed {study.allocation_seed}")
    for c in study.conditions:
        comp = ", leader compensation" if c.compensation else ""
        print(f"  {c.key}: {c.blind_label} -> {c.feedback_law}, k_f = {c.k_f:g}{comp}")
    return 0


# --- list ---------------------------------------------------------------------------------


def _build_list(p: argparse.ArgumentParser) -> None:
    del p


def _list(args: argparse.Namespace, session: Session) -> int:
    from gelloforce.studies.service import list_studies

    studies = list_studies(session)
    if not studies:
        print("no studies yet (create one with `gelloforce study create`)")
    for s in studies:
        active = sum(not p.withdrawn for p in s.participants)
        labels = " / ".join(c.blind_label for c in s.conditions)
        print(
            f"{s.id}\t{s.name}\t{s.task}\t{labels}\t{active} active, {len(s.participants) - active} withdrawn"
        )
    return 0


# --- enroll / withdraw / delete -----------------------------------------------------------


def _build_enroll(p: argparse.ArgumentParser) -> None:
    from gelloforce.studies.schemas import EXPERIENCE_LEVELS

    p.add_argument("study", help="study name or id")
    p.add_argument("--code", help="pseudonymous code (default: drawn, e.g. P-7KQ2XM)")
    p.add_argument("--consent", action="store_true", help="record informed consent now")
    p.add_argument("--age", type=int)
    p.add_argument("--gender")
    p.add_argument("--robot-experience", choices=EXPERIENCE_LEVELS)
    p.add_argument("--teleop-experience", choices=EXPERIENCE_LEVELS)


def _enroll(args: argparse.Namespace, session: Session) -> int:
    from gelloforce.studies.models import utcnow
    from gelloforce.studies.schemas import DemographicsSpec
    from gelloforce.studies.service import enroll_participant, get_study

    study = get_study(session, args.study)
    fields = (args.age, args.gender, args.robot_experience, args.teleop_experience)
    demographics = (
        DemographicsSpec(args.age, args.gender, args.robot_experience, args.teleop_experience)
        if any(f is not None for f in fields)
        else None
    )
    p = enroll_participant(
        session,
        study,
        args.code,
        consent_at=utcnow() if args.consent else None,
        demographics=demographics,
    )
    order = " then ".join(study.condition(k).blind_label for k in p.sequence)
    print(f"enrolled {p.code} in {study.name!r}: {order}")
    return 0


def _build_code(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", help="study name or id")
    p.add_argument("code", help="participant code")


def _build_withdraw(p: argparse.ArgumentParser) -> None:
    _build_code(p)
    p.add_argument(
        "--no-refill",
        action="store_true",
        help="do not give the slot's sequence to the next enrolment",
    )


def _withdraw(args: argparse.Namespace, session: Session) -> int:
    from gelloforce.studies.service import get_participant, get_study, withdraw

    study = get_study(session, args.study)
    p = withdraw(session, get_participant(session, study, args.code), refill=not args.no_refill)
    print(
        f"withdrew {p.code}"
        + ("" if args.no_refill else "; the slot will be refilled with the same sequence")
    )
    return 0


def _build_delete(p: argparse.ArgumentParser) -> None:
    _build_code(p)
    p.add_argument("--yes", action="store_true", help="confirm: deletion cannot be undone")
    p.add_argument(
        "--delete-files", action="store_true", help="also delete linked episode/telemetry files"
    )


def _delete(args: argparse.Namespace, session: Session) -> int:
    from gelloforce.studies.errors import StudyValidationError
    from gelloforce.studies.service import delete_participant, get_participant, get_study

    study = get_study(session, args.study)
    participant = get_participant(session, study, args.code)
    if not args.yes:
        raise StudyValidationError(
            f"deleting {args.code} removes all their data for good; add --yes to confirm"
        )
    report = delete_participant(session, participant, delete_files=args.delete_files)
    print(f"deleted {report.code} and every row about them")
    if report.files:
        verb = "deleted" if report.files_deleted else "left on disk (use --delete-files)"
        print(f"{len(report.files)} linked file(s) {verb}:")
        for f in report.files:
            print(f"  {f}")
    return 0


# --- record-tlx ---------------------------------------------------------------------------


def _build_record_tlx(p: argparse.ArgumentParser) -> None:
    from gelloforce.studies.tlx import SUBSCALES

    _build_code(p)
    p.add_argument(
        "--condition", required=True, help='condition key or blind label, e.g. "Controller A"'
    )
    for s in SUBSCALES:
        p.add_argument(
            f"--{s.key}",
            type=int,
            help=f'{s.title}: "{s.question}" 0 = {s.low_anchor}, 100 = {s.high_anchor}',
        )


def _record_tlx(args: argparse.Namespace, session: Session) -> int:
    from gelloforce.studies.answers import submit_tlx
    from gelloforce.studies.service import get_participant, get_study
    from gelloforce.studies.tlx import SUBSCALE_KEYS

    study = get_study(session, args.study)
    participant = get_participant(session, study, args.code)
    ratings = {k: getattr(args, k) for k in SUBSCALE_KEYS if getattr(args, k) is not None}
    response = submit_tlx(session, participant, args.condition, ratings)
    print(
        f"recorded TLX of {participant.code} for {response.condition.blind_label}: raw TLX {response.raw_score:.1f}"
    )
    return 0


# --- analyze / export ---------------------------------------------------------------------


def _build_analyze(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", help="study name or id")
    p.add_argument(
        "--out", type=Path, help="write analysis.md, analysis.csv and tlx_boxplot.png here"
    )
    p.add_argument("--zero-method", choices=("wilcox", "pratt", "zsplit"), default="wilcox")


def _analyze(args: argparse.Namespace, session: Session) -> int:
    from gelloforce.studies.analysis import analyze
    from gelloforce.studies.service import get_study

    result = analyze(session, get_study(session, args.study), zero_method=args.zero_method)
    session.rollback()  # end the transaction (and its SQLite lock) before the slow plotting
    markdown = result.to_markdown()
    print(markdown)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "analysis.md").write_text(markdown, encoding="utf-8")
        result.to_csv(args.out / "analysis.csv")
        result.boxplot(args.out / "tlx_boxplot.png")
        print(f"wrote analysis.md, analysis.csv, tlx_boxplot.png to {args.out}")
    return 0


def _build_export(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", help="study name or id")
    p.add_argument("out", type=Path, help="CSV file to write (long format)")
    p.add_argument(
        "--trials",
        action="store_true",
        help="write the trials instead: one row per participant and condition with "
        "success, task time, notes and recordings",
    )


def _export(args: argparse.Namespace, session: Session) -> int:
    from gelloforce.studies.export import export_long_csv
    from gelloforce.studies.service import get_study
    from gelloforce.studies.trials import export_trials_csv

    export = export_trials_csv if args.trials else export_long_csv
    n = export(session, get_study(session, args.study), args.out)
    print(f"wrote {n} rows to {args.out}")
    return 0


_VERBS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None], Callable[..., int]]] = {
    "create": ("create a study with two blind-labelled conditions", _build_create, _create),
    "list": ("list studies", _build_list, _list),
    "enroll": (
        "enrol a participant (sequence fixed from the concealed table)",
        _build_enroll,
        _enroll,
    ),
    "withdraw": (
        "withdraw a participant (slot refilled with the same sequence)",
        _build_withdraw,
        _withdraw,
    ),
    "delete-participant": ("delete a participant and every trace of them", _build_delete, _delete),
    "record-tlx": (
        "enter a NASA-TLX answer (e.g. from a paper form)",
        _build_record_tlx,
        _record_tlx,
    ),
    "analyze": (
        "Table II, Wilcoxon, Bonferroni, effect size, order check",
        _build_analyze,
        _analyze,
    ),
    "export": ("export TLX answers as a long-format CSV", _build_export, _export),
}
