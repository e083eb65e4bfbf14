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
        for c in components:
            if not isinstance(c, LoopComponent):
                raise TypeError(f"a loop component must be a LoopComponent (got {type(c).__name__})")
        self.components = tuple(c for c in components if not (c.wraps and not c.writes and c.identity()))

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
        one; a wrapper goes after the last writer, wrapper or term of the signal it wraps (a composed signal is
        wrapped once its every term is in); otherwise at the end."""
        comps = list(self.components)
        for name in component.writes:
            old = self.writer(name)
            if old is not None:
                lost = [(target, term) for target, term, _ in old.contributes
                        if (target, term) not in {(t, n) for t, n, _ in component.contributes}]
                if lost:
                    target, term = lost[0]
                    raise LoopError(f"{component.label} replaces {old.label} as the writer of {name!r} but does not "
                                    f"contribute {term!r} to {target!r} as it did (declare contributes = "
                                    f"(({target!r}, {term!r}, +1 or -1),))")
                comps[comps.index(old)] = component
                return ClosedLoop(comps)
        for name in component.wraps:
            last = max((i for i, c in enumerate(comps) if name in c.writes or name in c.wraps
                        or any(target == name for target, _, _ in c.contributes)), default=None)
            if last is None:
                raise LoopError(f"{component.label} wraps {name!r}, which no component of the loop writes")
            comps.insert(last + 1, component)
            return ClosedLoop(comps)
        return ClosedLoop(comps + [component])

    def check(self, ctx: LoopContext):
        """Check the wiring for the context's plant; returns ``(widths, composed)``: ``{signal: width}`` and
        ``{composed signal: (position after which it is formed, ((term, sign), ...))}``.

        A signal is ready once its writer and every wrapper of it have run (a composed signal: once each of its
        terms is ready); a component reads it only then, and a wrapper of it runs after its writer."""
        widths, writer, wrappers, terms = {}, {}, {}, {}
        for i, c in enumerate(self.components):
            rate = c.rate
            if not (isinstance(rate, (int, np.integer)) and rate >= 1):
                raise LoopError(f"{c.label}: rate must be an integer >= 1 (samples of the loop; got {rate!r})")
            declared = c.signals(ctx)
            for name in c.wraps:
                wrappers.setdefault(name, []).append(i)
            for name, w in declared.items():
                if name in c.wraps:
                    continue
                if name in writer:
                    raise LoopError(f"{name!r} is written by {self.components[writer[name]].label} and by "
                                    f"{c.label}: a signal has one writer (several parts of one signal are declared "
                                    "as contributions)")
                writer[name], widths[name] = i, int(w)
            for target, term, sign in c.contributes:
                if term not in c.writes:
                    raise LoopError(f"{c.label} contributes {term!r} to {target!r} but does not write it")
                if sign not in (1, -1):
                    raise LoopError(f"{c.label}: the sign of its term of {target!r} must be +1 or -1 (got {sign!r})")
                terms.setdefault(target, []).append((term, sign))
        ready = {name: max([pos] + wrappers.get(name, [])) for name, pos in writer.items()}
        composed = {}
        for target, parts in terms.items():
            if target in writer:
                raise LoopError(f"{target!r} is composed of {', '.join(t for t, _ in parts)} and also written by "
                                f"{self.components[writer[target]].label}")
            ws = {widths[t] for t, _ in parts}
            if len(ws) != 1:
                raise LoopError(f"the terms of {target!r} ({', '.join(t for t, _ in parts)}) differ in width")
            widths[target] = ws.pop()
            formed = max(ready[t] for t, _ in parts)
            composed[target] = (formed, tuple(parts))
            ready[target] = max([formed] + wrappers.get(target, []))
            early = [w for w in wrappers.get(target, []) if w <= formed]
            if early:
                last = max(parts, key=lambda p: ready[p[0]])[0]
                raise LoopError(f"{self.components[early[0]].label} wraps {target!r} before its term {last!r} is "
                                f"ready ({self.components[ready[last]].label}): a composed signal is wrapped after "
                                "its last term")
        for name, at in wrappers.items():
            formed = writer.get(name, composed.get(name, (None,))[0])
            if formed is None:
                raise LoopError(f"{self.components[at[0]].label} wraps {name!r}, which no component of the loop "
                                "writes")
            if at[0] <= formed:
                raise LoopError(f"{self.components[at[0]].label} wraps {name!r} before "
                                f"{self.components[formed].label} writes it")
            for i in at:
                w = self.components[i].signals(ctx).get(name, widths[name])
                if int(w) != widths[name]:
                    raise LoopError(f"{self.components[i].label} wraps {name!r} of width {widths[name]} as width {w}")
        for i, c in enumerate(self.components):
            for name in c.reads:
                if name in EXOGENOUS:
                    continue
                if name not in ready:
                    raise LoopError(f"{c.label} reads {name!r}, which no component of the loop writes "
                                    f"(written: {', '.join(sorted(ready))})")
                if ready[name] >= i:
                    raise LoopError(self._too_early(c, i, name, writer, wrappers, composed))
            for name in c.observes:
                if name not in ready and name not in EXOGENOUS:
                    raise LoopError(f"{c.label} observes {name!r}, which no component of the loop writes")
        return widths, composed

    def _too_early(self, c, i, name, writer, wrappers, composed):
        """The message of component ``c`` (position ``i``) reading ``name`` before it is ready."""
        if name in composed and composed[name][0] >= i:
            return (f"{c.label} reads {name!r} before its last term is written "
                    f"({self.components[composed[name][0]].label})")
        if name in writer and writer[name] >= i:
            return f"{c.label} reads {name!r} before {self.components[writer[name]].label} writes it: move it after"
        w = min(p for p in wrappers.get(name, []) if p >= i)
        return (f"{c.label} reads {name!r} before {self.components[w].label} rewrites it: a signal is read once "
                "its wrappers have run")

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
            rate = int(c.rate)
            reads = None if c.trusted else tuple(dict.fromkeys(tuple(c.reads) + tuple(c.wraps)))
            output = c.output if c.trusted else _checked(c, {n: widths[n] for n in tuple(c.writes) + tuple(c.wraps)},
                                                         B)
            write = getattr(c, "write", None) if c.trusted and rate == 1 else None  # a block writes into the sample
            outs.append((output, write, reads, tuple(after.get(i, ())), rate, i))
            if c.has_update():
                seen = None if c.trusted else tuple(dict.fromkeys(tuple(c.reads) + tuple(c.wraps) +
                                                                  tuple(c.observes) + tuple(c.writes)))
                ups.append((c.update, seen, rate))
        held = [None] * len(outs)
        for k in range(N):
            s = {"t": t[k], "r": r_all[k]}
            for output, write, reads, done, rate, i in outs:
                if write is not None:
                    write(k, s)
                    for target, terms in done:
                        s[target] = s[terms] if terms.__class__ is str else _compose(s, terms)
                    continue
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


def _checked(c, want, B):
    """``c.output`` checking what it returns: exactly the signals it declares, each ``(B, width)``."""
    def output(k, s):
        out = c.output(k, s)
        if not isinstance(out, dict) or set(out) != set(want):
            got = sorted(out) if isinstance(out, dict) else type(out).__name__
            raise LoopError(f"{c.label}.output() at sample {k} returned {got}; it declares "
                            f"{sorted(want)} (writes and wraps)")
        for name, v in out.items():
            if np.shape(v) != (B, want[name]):
                raise LoopError(f"{c.label}.output() at sample {k}: {name!r} has shape {np.shape(v)}, expected "
                                f"({B}, {want[name]})")
        return out

    return output


def _compose(s, terms):
    """The sum of the signed terms in declared order (one term with sign +1: the term itself, not a copy)."""
    (first, sign), rest = terms[0], terms[1:]
    v = s[first] if sign > 0 else -s[first]
    for name, sign in rest:
        v = v + s[name] if sign > 0 else v - s[name]
    return v
