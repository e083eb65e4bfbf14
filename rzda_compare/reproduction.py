"""A paper's reproduction as a plugin: which studies ``rzda reproduce`` runs and what its report adds.

The framework knows no paper.  A plugin declares a :class:`Reproduction` (the
studies, how the moderate and quick versions are cut, the paper's detector,
short names of its scenarios) and may override :meth:`Reproduction.notes`
(errata with evidence), :meth:`Reproduction.reasons` and
:meth:`Reproduction.figures`.  It is registered under the entry-point group
``rzda_compare.reproductions``::

    [project.entry-points."rzda_compare.reproductions"]
    behnia2025 = "rzda_compare.four_tank.paper:BEHNIA2025"

A report of study folders includes a reproduction's pages when one of its
studies is among them (:func:`reproduction_of`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Reproduction", "available_reproductions", "get_reproduction", "reproduction_of"]

GROUP = "rzda_compare.reproductions"


@dataclass(frozen=True)
class Reproduction:
    """The reproduction of one paper.

    Parameters
    ----------
    name : str
        Registry name (``rzda reproduce --paper NAME``).
    title : str
        Title of the report ``rzda reproduce`` writes.
    studies : tuple of str
        The shipped studies it runs, in order (names of ``studies/<name>.toml``).
    as_shipped : tuple of str
        Studies run with their own run counts; the others get :attr:`moderate`.
    moderate : dict
        ``{field path: value}`` applied to the other studies (fewer runs per case).
    quick : dict
        ``{field path: value}`` of ``--quick`` (a pipeline check, not results).
    quick_sweeps : dict
        ``{study: {field path: value}}``: fewer swept values under ``--quick``.
    labels : dict
        ``{study: short name}`` in the report's tables (e.g. ``"A"`` for scenario A).
    detector : str, optional
        The paper's detector (a registered kind): the verdict says where it holds and which detectors
        hold in more conditions.
    default : bool
        ``rzda reproduce`` runs it when no ``--paper`` is given and several are registered (at most one is).
    """

    name: str
    title: str
    studies: tuple
    as_shipped: tuple = ()
    moderate: dict = field(default_factory=dict)
    quick: dict = field(default_factory=dict)
    quick_sweeps: dict = field(default_factory=dict)
    labels: dict = field(default_factory=dict)
    detector: str | None = None
    default: bool = False

    def notes(self):
        """``[(printed, what goes wrong, implemented[, key])]``: the paper's errata with evidence (default none).

        Returns
        -------
        list of tuple
            One row per note; the optional ``key`` names it for :meth:`reasons`.
        """
        return []

    def reasons(self):
        """Why a measured index differs from the paper's (default none).

        Returns
        -------
        dict
            ``{(study, index): (reason, note keys)}``; ``index`` is ``detection_time``, ``false_alarms`` or
            ``gamma:<mitigator label>``; a study or label of ``*`` matches any.
        """
        return {}

    def figures(self):
        """The paper's figures mapped to report pages (default none).

        Returns
        -------
        tuple
            ``(figure, what it shows, study, page key)``; page keys ``outputs``, ``residuals``, ``zero``,
            ``recovery``, ``gamma``, ``cases``, ``indices``; ``None`` for a figure that is not a plot of data;
            a study of ``*``: that page of every study.
        """
        return ()

    def pages(self, studies):
        """The reproduction's own report pages, from the loaded study folders (default none).

        Parameters
        ----------
        studies : dict
            ``{study name: loaded study folder}`` (:func:`rzda_compare.report.folders.load_study_folder`).

        Returns
        -------
        list of tuple
            ``(key, contents, make, caption)``: the page's key (``<study>/<page>``, as :meth:`figures` names
            it), its line in the contents, a function that returns the figure, and its caption.
        """
        return []

    def label(self, study):
        """The short name of ``study`` in the report's tables (its name when none is declared).

        Parameters
        ----------
        study : str
            A study name.

        Returns
        -------
        str
        """
        return self.labels.get(study, study)


def available_reproductions() -> dict:
    """The registered reproductions.

    Returns
    -------
    dict
        ``{name: Reproduction}`` from the ``rzda_compare.reproductions`` entry points.
    """
    from importlib.metadata import entry_points

    out = {}
    for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name):
        rep = ep.load()
        if not isinstance(rep, Reproduction):
            raise TypeError(f"entry point {GROUP}:{ep.name} = {ep.value} is not a Reproduction (got "
                            f"{type(rep).__name__})")
        out[ep.name] = rep
    return out


def get_reproduction(name=None) -> Reproduction:
    """One registered reproduction: ``name``, or the only one when ``name`` is ``None``.

    Parameters
    ----------
    name : str, optional
        Its registry name.

    Returns
    -------
    Reproduction

    Raises
    ------
    ValueError
        For an unknown name, or no name with none or several registered.
    """
    reps = available_reproductions()
    if name is None:
        if len(reps) == 1:
            return next(iter(reps.values()))
        default = [r for r in reps.values() if r.default]
        if len(default) != 1:
            raise ValueError(f"--paper: name one of the registered reproductions ({', '.join(reps) or 'none'})")
        return default[0]
    if name not in reps:
        raise ValueError(f"--paper: unknown reproduction {name!r} (registered: {', '.join(reps) or 'none'})")
    return reps[name]


def reproduction_of(study_names) -> Reproduction | None:
    """The registered reproduction that one of ``study_names`` belongs to (the first by name), or ``None``.

    Parameters
    ----------
    study_names : iterable of str
        Names of the studies a report shows.

    Returns
    -------
    Reproduction or None
    """
    names = set(study_names)
    return next((r for r in available_reproductions().values() if names & set(r.studies)), None)
