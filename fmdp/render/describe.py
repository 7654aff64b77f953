"""A text description of a structured MDP, for ``fmdp info`` and notebooks."""

from __future__ import annotations

from fmdp.model.mdp import FLAT_LIMIT_BYTES, StructuredMDP

__all__ = ["describe", "cpd_table"]


def _bytes(n: int) -> str:
    """Exact bytes, with a binary unit beside them from 1 KiB up."""
    exact = f"{n:,} B"
    for unit, size in (("GiB", 1024**3), ("MiB", 1024**2), ("KiB", 1024)):
        if n >= size:
            return f"{exact} ({n / size:.1f} {unit})"
    return exact


def cpd_table(mdp: StructuredMDP) -> list[tuple[str, str, tuple[str, ...], list[str], int, int]]:
    """Unique CPDs: (origin, node, parents, actions using it, entries, bytes of its table)."""
    rows: dict[int, list] = {}
    for a in mdp.actions:
        net = mdp.networks[a]
        for child, cpd in net.cpds.items():
            entry = rows.setdefault(id(cpd), [cpd.origin, net.node(child), cpd.parents, [], cpd.table.size, cpd.nbytes])
            entry[3].append(a)
    return [tuple(r) for r in rows.values()]


def describe(mdp: StructuredMDP) -> str:
    """Variables, actions with the parents of each next-slice node, and table sizes and bytes."""
    lines = [f"{mdp.name}  ({mdp.source})" if mdp.source else mdp.name]
    horizon = f", horizon {mdp.horizon}" if mdp.horizon else ""
    lines.append(f"  {len(mdp.space)} variables, {mdp.space.size:,} states; {len(mdp.actions)} actions; discount {mdp.discount:g}{horizon}")
    blocks = {k: v for k, v in mdp.parameters.items() if isinstance(v, str) and "\n" in v.strip("\n")}
    inline = {k: v for k, v in mdp.parameters.items() if k not in blocks}
    if inline:
        lines.append("parameters: " + ", ".join(f"{k}={v!r}" for k, v in inline.items()))
    for name, text in blocks.items():  # multi-line parameters (maps) as they are written
        lines.append(f"{name}:")
        lines.extend(f"  {row}" for row in text.strip("\n").splitlines())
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
    layout = "one model, the action as a root" if len(mdp.compiled) == 1 else "one model per action (their arcs together are cyclic)"
    lines.append(
        f"CPDs: {len(table)} unique for {refs} (action, node) pairs; {total_entries:,} entries, {_bytes(sum(r[5] for r in table))}"
    )
    lines.append(f"compiled tables: {_bytes(mdp.table_bytes())} with log and cumulative tables ({layout}; shared CPDs counted once)")
    for origin, node, parents, actions, entries, nbytes in sorted(table, key=lambda r: -r[5])[:12]:
        used = (
            "all actions" if len(actions) == len(mdp.actions) else (", ".join(actions) if len(actions) <= 3 else f"{len(actions)} actions")
        )
        lines.append(f"  {origin or node}: P({node} | {', '.join(parents) or '-'})  {entries:,} entries, {_bytes(nbytes)}  [{used}]")
    if len(table) > 12:
        lines.append(f"  ... and {len(table) - 12} smaller")
    flat = mdp.flat_bytes()
    if flat <= FLAT_LIMIT_BYTES:
        lines.append(f"flat export P[A,S,S] + R[S,A]: {_bytes(flat)}")
    else:
        lines.append(f"flat export P[A,S,S] + R[S,A]: would need {flat:.2e} B, past the {FLAT_LIMIT_BYTES / 2**30:g} GiB limit")
    for schema in mdp.schemas.values():
        lines.extend(describe_schema(schema))
    return "\n".join(lines)


def describe_schema(schema) -> list[str]:
    """A deictic option schema: pointers, their configurations, and the dependency analysis."""
    option = schema.option_mdp
    lines = [
        f"schema {schema.name!r} over option MDP {option.name!r} ({option.source or 'in memory'}): |H| = {schema.n_candidates:,} bindings"
    ]
    if schema.background:
        lines.append("  background: " + ", ".join(f"{o} <- {w}" for o, w in schema.background.items()))
    for p in schema.pointers:
        shown = ", ".join(p.labels[:8]) + (", ..." if len(p) > 8 else "")
        lines.append(f"  pointer {p.name}: slots {', '.join(p.slots)}; {len(p)} configurations ({shown})")
        if p.confirm is not None:
            lines.append(f"    confirmed when {p.confirm.describe()} (on exactly one admissible candidate)")
    lines.append("  distinct bindings: " + ("yes (configurations sharing a world feature exclude each other)" if schema.distinct else "no"))
    if schema.reference is not None:
        changed = {k: v for k, v in schema.reference.parameters.items() if schema.option_mdp.parameters.get(k) != v}
        lines.append(
            f"  reference model (ratio likelihood): {schema.reference.name} with {', '.join(f'{k}={v!r}' for k, v in changed.items()) or 'the same parameters'}"
        )
    lines.append(f"  weight components (L = {len(schema.components)}, from the option MDP's 2-TBNs):")
    for c in schema.components:
        lines.append(f"    {c.describe()}; P^l_O = product of {len(c.features)} CPD(s) per action")
    return lines
