""":class:`ClosedLoop`: an ordered list of loop components, its wiring checked once, and the scheduler that runs
it sample by sample on numpy (each component may call its own compiled kernel)."""

from __future__ import annotations

import numpy as np

from .contract import LoopComponent, LoopContext, LoopError

__all__ = ["ClosedLoop", "EXOGENOUS"]

#: Signals the scheduler writes at every sample: the time and the reference.
EXOGENOUS = ("t", "r")


class ClosedLoop:
    """The closed loop as data: components in the order their outputs are computed at each sample.

    Parameters
    ----------
    components : sequence of LoopComponent
        In output order.  Wrappers that change nothing (:meth:`LoopComponent.identity`) are left out.

    The wiring is checked by :meth:`check` (called by :meth:`start`): every signal a component reads is
    exogenous (:data:`EXOGENOUS`), written earlier in the list, or a composed signal whose every term is
    written earlier; every signal it observes in its update phase is written somewhere; no signal is
    written by two components (a composed signal is written only through its terms; a wrapper rewrites
    a signal after its writer).

    Examples
    --------
    A loop is the default one of :func:`~rzda_compare.engine.simulate` with a part changed::

        loop = ClosedLoop(default_components(...)).inserted(ActuatorLag(tau=2.0))
    """

    def __init__(self, components):
        comps = [c for c in components if not (c.wraps and not c.writes and c.identity())]
        for c in comps:
            if not isinstance(c, LoopComponent):
                raise TypeError(f"a loop component must be a LoopComponent (got {type(c).__name__})")
        self.components = tuple(comps)

    def __repr__(self):
        return "ClosedLoop(" + " -> ".join(c.label for c in self.components) + ")"

    def __iter__(self):
        return iter(self.components)

    def find(self, role):
        """The components of ``role`` (:attr:`LoopComponent.role`), in order."""
        return [c for c in self.components if c.role == role]

    def writer(self, name):
        """The component that writes ``name`` (not a wrapper), or ``None``."""
        for c in self.components:
            if name in c.writes:
                return c
        return None

    def inserted(self, component):
        """A loop with ``component`` added: a component that writes a signal another one writes replaces that
        one; a wrapper goes after the last writer or wrapper of the signal it wraps; otherwise at the end."""
        comps = list(self.components)
        for name in component.writes:
            old = self.writer(name)
            if old is not None:
                comps[comps.index(old)] = component
                return ClosedLoop(comps)
        for name in component.wraps:
            last = max((i for i, c in enumerate(comps) if name in c.writes or name in c.wraps), default=None)
            if last is None:
                raise LoopError(f"{component.label} wraps {name!r}, which no component of the loop writes")
            comps.insert(last + 1, component)
            return ClosedLoop(comps)
        return ClosedLoop(comps + [component])

    def check(self, ctx: LoopContext):
        """Check the wiring for the context's plant; returns ``(widths, composed)``: ``{signal: width}`` and
        ``{composed signal: (position of its last term's writer, ((term, sign), ...))}``."""
        widths, writer, composed = {}, {}, {}
        for i, c in enumerate(self.components):
            for name, w in c.signals(ctx).items():
                if name in c.wraps:
                    if name not in writer:
                        raise LoopError(f"{c.label} wraps {name!r} before any component writes it")
                    if widths[name] != w:
                        raise LoopError(f"{c.label} wraps {name!r} of width {widths[name]} as width {w}")
                    continue
                if name in writer:
                    raise LoopError(f"{name!r} is written by {writer[name].label} and by {c.label}: a signal has "
                                    "one writer (several parts of one signal are declared as contributions)")
                writer[name], widths[name] = c, int(w)
            for target, term, sign in c.contributes:
                if term not in c.writes:
                    raise LoopError(f"{c.label} contributes {term!r} to {target!r} but does not write it")
                if sign not in (1, -1):
                    raise LoopError(f"{c.label}: the sign of its term of {target!r} must be +1 or -1 (got {sign!r})")
                last, terms = composed.get(target, (i, ()))
                composed[target] = (i, terms + ((term, sign),))
        for target, (_, terms) in composed.items():
            if target in writer:
                raise LoopError(f"{target!r} is composed of {', '.join(t for t, _ in terms)} and also written by "
                                f"{writer[target].label}")
            ws = {widths[t] for t, _ in terms}
            if len(ws) != 1:
                raise LoopError(f"the terms of {target!r} ({', '.join(t for t, _ in terms)}) differ in width")
            widths[target] = ws.pop()
        for i, c in enumerate(self.components):
            for name in tuple(c.reads) + tuple(c.wraps):
                if name in EXOGENOUS:
                    continue
                if name in composed:
                    if composed[name][0] >= i:
                        raise LoopError(f"{c.label} reads {name!r} before its last term is written "
                                        f"({self.components[composed[name][0]].label})")
                    continue
                if name not in writer:
                    raise LoopError(f"{c.label} reads {name!r}, which no component of the loop writes "
                                    f"(written: {', '.join(sorted(writer))})")
                if self.components.index(writer[name]) >= i:
                    raise LoopError(f"{c.label} reads {name!r} before {writer[name].label} writes it: move "
                                    f"{c.label} after it")
            for name in c.observes:
                if name not in writer and name not in composed and name not in EXOGENOUS:
                    raise LoopError(f"{c.label} observes {name!r}, which no component of the loop writes")
        return widths, composed

    def start(self, ctx: LoopContext):
        """Check the wiring and start every component; returns :meth:`check`'s result."""
        wiring = self.check(ctx)
        for c in self.components:
            c.start(ctx)
        return wiring

    def run(self, ctx: LoopContext, r_all, keep, *, wiring=None, missing=None):
        """Run the loop over the samples of ``ctx``; time-major records ``{name: (N, B, width)}`` of the signals
        in ``keep`` (a signal the loop does not write is recorded as ``missing[name]``'s fill: ``0`` or ``nan``).

        ``wiring`` is :meth:`start`'s result (the components already started); else the loop is started here.
        """
        widths, composed = self.start(ctx) if wiring is None else wiring
        t = ctx.t
        N, B = len(t), ctx.n_runs
        missing = missing or {}
        rec = {}
        for name in keep:
            if name == "alarm":
                rec[name] = np.zeros((N, B), dtype=bool)
            elif name in widths:
                rec[name] = np.zeros((N, B, widths[name]))
            elif name in missing:
                width, fill = missing[name]
                rec[name] = np.full((N, B, width), fill)
        recs = [(rec[n], n) for n in rec if n in widths]
        after = {}  # position -> the composed signals complete after that component's output
        for target, (last, terms) in composed.items():  # one term of sign +1: the term itself (by its name)
            after.setdefault(last, []).append((target, terms[0][0] if terms == ((terms[0][0], 1),) else tuple(terms)))
        # a trusted component (the framework's own blocks, which hand the object they wrap exactly what it
        # declares) reads the sample's mapping itself; any other gets a mapping of what it declares only
        outs, ups = [], []
        for i, c in enumerate(self.components):
            rate = max(int(c.rate), 1)
            reads = None if c.trusted else tuple(dict.fromkeys(tuple(c.reads) + tuple(c.wraps)))
            outs.append((c.output, reads, tuple(after.get(i, ())), rate, i))
            if c.has_update():
                seen = None if c.trusted else tuple(dict.fromkeys(tuple(c.reads) + tuple(c.wraps) +
                                                                  tuple(c.observes) + tuple(c.writes)))
                ups.append((c.update, seen, rate))
        held = [None] * len(outs)
        for k in range(N):
            s = {"t": t[k], "r": r_all[k]}
            for output, reads, done, rate, i in outs:
                if rate == 1:
                    out = output(k, s if reads is None else {n: s[n] for n in reads})
                elif k % rate == 0 or held[i] is None:  # another rate: its outputs held between its samples
                    out = held[i] = output(k, s if reads is None else {n: s[n] for n in reads})
                else:
                    out = held[i]
                s.update(out)
                for target, terms in done:
                    s[target] = s[terms] if terms.__class__ is str else _compose(s, terms)
            for arr, name in recs:
                arr[k] = s[name]
            for update, seen, rate in ups:
                if rate == 1 or k % rate == 0:
                    update(k, s if seen is None else {n: s[n] for n in seen if n in s})
        return rec


def _compose(s, terms):
    """The sum of the signed terms in declared order (one term with sign +1: the term itself, not a copy)."""
    (first, sign), rest = terms[0], terms[1:]
    v = s[first] if sign > 0 else -s[first]
    for name, sign in rest:
        v = v + s[name] if sign > 0 else v - s[name]
    return v
