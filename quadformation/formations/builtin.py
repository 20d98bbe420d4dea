"""The built-in strategies' declarations: potential fields and offsets, registered through
the entry-point group ``quadformation.formations`` as a plug-in's would be.

Light on purpose (the registry imports it whenever scenarios are read): the kernels are
in :mod:`quadformation.formations.potential` and :mod:`quadformation.formations.offsets`,
imported by ``build``.
"""

from __future__ import annotations

from quadformation.config.strategies import Formation


def compile_config(config, n_followers: int):
    """The built-in strategy of a :class:`~quadformation.config.formation.FormationConfig`
    (its ``mode``, potential or offsets) as a
    :class:`~quadformation.formations.base.CompiledFormation`."""
    if config.mode == "offsets":
        from quadformation.formations.offsets import compile_offsets

        return compile_offsets(config, n_followers)
    if config.mode == "potential":
        from quadformation.formations.potential import compile_potential

        return compile_potential(config)
    raise ValueError(f"formation.mode = {config.mode!r} is not built from a FormationConfig; "
                     "build it from its scenario (its Formation's build)")


def _build(sc):
    return compile_config(sc.formation_config(), sc.n_followers)


POTENTIAL = Formation(name="potential", build=_build,
                      doc="the paper's potential fields (Eq. 30-36): attraction to the "
                          "leader at R, repulsion from neighbours closer than d")
def _offsets(sc):
    return sc.formation_config().offsets


OFFSETS = Formation(name="offsets", build=_build, target=_offsets,
                    doc="fixed offsets from the leader (Eq. 27): each follower tracks the "
                        "leader's state moved by its offset")
