"""The study's protocol: what a session is. The study file (`config`, checked by
`config_check`, its texts filled by `templating`), the vocabulary, the steps and inputs, the
action budgets, performance, the log header's record and schema versions, and the protocol as
a state machine (`engine`). No files, locks or persistence: those are the store's
(`lfdtui.store`), which uses this package and is never imported by it.

Kept import-light on purpose (no numpy, no textual here): import the submodules you need,
e.g. ``from lfdtui.study.config import load_study``.
"""
