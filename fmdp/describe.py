"""A text description of a structured MDP, for ``fmdp info`` and notebooks."""

from __future__ import annotations

from .mdp import StructuredMDP
from .network import next_name

__all__ = ["describe", "cpd_table"]


def _bytes(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:,} {unit}" if unit == "B" else f"{n:,.1f} {unit}"
        n /= 1024
    raise AssertionError


def cpd_table(mdp: StructuredMDP) -> list[tuple[str, str, tuple[str, ...], list[str], int, int]]:
    """Unique CPDs: (origin, child, parents, actions using it, entries, compiled bytes)."""
    mdp.compiled
    rows: dict[int, list] = {}
    for a in mdp.actions:
        for child, cpd in mdp.networks[a].cpds.items():
            entry = rows.setdefault(id(cpd), [cpd.origin, child, cpd.parents, [], cpd.table.size, mdp._compiled_cpds[id(cpd)].nbytes])
            entry[3].append(a)
    return [tuple(r) for r in rows.values()]


def describe(mdp: StructuredMDP) -> str:
    """Variables, actions with the parents of each next-slice node, and table sizes and bytes."""
    lines = [f"{mdp.name}  ({mdp.source})" if mdp.source else mdp.name]
    horizon = f", horizon {mdp.horizon}" if mdp.horizon else ""
    lines.append(
        f"  {len(mdp.space)} variables, {mdp.space.size:,} states; {len(mdp.actions)} actions; discount {mdp.discount:g}{horizon}"
    )
    if mdp.parameters:
        lines.append("parameters: " + ", ".join(f"{k}={v!r}" for k, v in mdp.parameters.items()))
    lines.append("variables:")
    width = max(len(v.name) for v in mdp.space)
    for v in mdp.space:
        lines.append(f"  {v.name:<{width}}  {{{', '.join(v.states)}}}")
    aux = {a.name: a for net in mdp.networks.values() for a in net.auxiliary}
    if aux:
        lines.append("auxiliary (deterministic) nodes:")
        lines.extend(f"  {a.name}  {{{', '.join(a.states)}}}" for a in aux.values())
    lines.append("actions (parents of each next-slice node, in topological order):")
    for a in mdp.actions:
        net = mdp.networks[a]
        parts = [f"{net.node(c)} <- {', '.join(net.cpds[c].parents) or '(none)'}" for c in net.order]
        lines.append(f"  {a}: " + "; ".join(parts))
    table = cpd_table(mdp)
    refs = sum(len(net.cpds) for net in mdp.networks.values())
    total_entries = sum(r[4] for r in table)
    lines.append(
        f"CPDs: {len(table)} unique for {refs} (action, node) pairs; {total_entries:,} table entries; "
        f"compiled tables {_bytes(mdp.table_bytes())} (shared CPDs counted once)"
    )
    for origin, child, parents, actions, entries, nbytes in sorted(table, key=lambda r: -r[5])[:12]:
        used = "all actions" if len(actions) == len(mdp.actions) else (", ".join(actions) if len(actions) <= 3 else f"{len(actions)} actions")
        lines.append(f"  {origin or next_name(child)}: P({child}' | {', '.join(parents) or '-'})  {entries:,} entries, {_bytes(nbytes)}  [{used}]")
    if len(table) > 12:
        lines.append(f"  ... and {len(table) - 12} smaller")
    flat = mdp.flat_bytes()
    lines.append(f"flat export P[A,S,S] + R[S,A]: {_bytes(flat)}")
    return "\n".join(lines)
