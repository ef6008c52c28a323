"""
The analysis report: a markdown summary with Table 4 / Table 5 style tables and PNG plots.

Layout of a report folder::

    DIR/report.md          tables over all bags, then one section per bag
    DIR/metrics.json       the metrics of every bag (what ``ehservo analyze --json`` prints)
    DIR/<bag name>/*.png   the plots of each bag
"""

import json
from pathlib import Path

from .paper import PAPER
from .plots import write_plots
from .tables import (format_bandwidth, format_chirps, format_comparison, format_setpoints,
                     format_steps, format_table4, format_table5)

__all__ = ['default_out_dir', 'write_report', 'format_summary']


def default_out_dir(bag):
    """Return the default report folder of a bag: ``<bag>_analysis`` beside it."""
    bag = Path(bag)
    stem = bag.stem if bag.is_file() else bag.name
    return bag.parent / f'{stem}_analysis'


def format_summary(analyses, compare=True):
    """
    Return the tables of ``analyses`` as markdown (empty tables left out).

    Table 4, the double-ten bandwidths, Table 5, steps, setpoint runs, chirps and, when
    ``compare`` and there are two bags or more, every bag side by side.
    """
    parts = [format_table4(analyses), format_bandwidth(analyses), format_table5(analyses),
             format_steps(analyses), format_setpoints(analyses), format_chirps(analyses)]
    if compare and len(analyses) > 1:
        parts.append('Side by side\n\n' + format_comparison(analyses))
    return '\n\n'.join(p for p in parts if p)


def _section(a, plots, out):
    lines = [f'## {a.name}', '', f'- bag: `{a.bag}`', f'- profile: **{a.profile}** '
             f'({a.sources.get("profile")})',
             f'- controller: **{a.controller}** ({a.sources.get("controller")})',
             f'- plant: {a.sources.get("plant")}']
    if 'reference' in a.sources:
        lines.append(f'- reference: {a.sources["reference"]}')
    if a.params:
        lines.append('- parameters: ' + ', '.join(f'{k} = {v:.6g}' if isinstance(v, float)
                                                  else f'{k} = {v}'
                                                  for k, v in a.params.items()))
    for note in a.notes:
        lines.append(f'- note: {note}')
    lines += ['', '| metric | value |', '| --- | --- |']
    for key, value in a.metrics.items():
        if key == 'bode':
            continue
        if isinstance(value, float):
            text = f'{value:.6g}'
        elif isinstance(value, dict):
            text = ', '.join(f'{k} = {v:.6g}' if isinstance(v, float) else f'{k} = {v}'
                             for k, v in value.items())
        else:
            text = str(value)
        lines.append(f'| {key} | {text} |')
    if plots:
        lines.append('')
        for name, path in plots.items():
            rel = Path(path).relative_to(out)
            lines.append(f'![{name}]({rel.as_posix()})')
    return '\n'.join(lines)


def write_report(analyses, out_dir, *, plots=True, preamble=(), summary=None, failed=None):
    """
    Write the report of ``analyses`` (a list of BagAnalysis) into ``out_dir``.

    Parameters
    ----------
    analyses : list of BagAnalysis
        The analysed bags.
    out_dir : str or pathlib.Path
        Report folder (created).
    plots : bool
        Write the PNG plots.
    preamble : sequence of str
        Markdown sections printed before the tables (e.g. the seed reproduction).
    summary : str, optional
        The tables (default: :func:`format_summary` of ``analyses``).
    failed : dict, optional
        ``{run: reason}`` of the runs that failed (not analysed): listed first, with the
        reason (e.g. a topic missing from the bag, with both counts).

    Returns
    -------
    pathlib.Path
        The ``report.md`` written.

    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = {}
    sections = []
    for a in analyses:
        # two bags of the same name (e.g. runs/A/sine and runs/B/sine) get distinct folders
        n = names.get(a.name, 0)
        names[a.name] = n + 1
        folder = out / (a.name if n == 0 else f'{a.name}_{n + 1}')
        written = write_plots(a, folder) if plots else {}
        sections.append(_section(a, written, out))
    # side by side stays readable up to a handful of bags
    if summary is None:
        summary = format_summary(analyses, compare=len(analyses) <= 6)
    failures = []
    if failed:
        failures = [f'## FAILED runs ({len(failed)}): not in the tables\n\n' + '\n'.join(
            f'- **{name}**: {reason}' for name, reason in sorted(failed.items()))]
    text = '\n\n'.join([f'# Analysis of {len(analyses)} bag(s)',
                        f'Paper columns quote {PAPER} (reference-plant.md sec. 5); every '
                        'other number is computed from the bags by `ehservo analyze`.']
                       + failures + list(preamble) + [summary] + sections) + '\n'
    report = out / 'report.md'
    report.write_text(text)
    (out / 'metrics.json').write_text(json.dumps([a.to_dict() for a in analyses], indent=1)
                                      + '\n')
    return report
