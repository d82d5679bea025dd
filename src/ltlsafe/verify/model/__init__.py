"""The chain being verified: :class:`~ltlsafe.verify.model.dtmc.DTMC`, its PRISM files
(:mod:`.prism_io`: explicit ``.tra``/``.lab``/``.srew`` and PRISM-language text, written and
read back) and the start state a non-uniform initial distribution needs (:mod:`.start_state`).
"""
