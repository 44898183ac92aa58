"""The model's vocabulary of bodies and interactions (docs/model.md): the codes that
:func:`shpbkit.model.build_model` stores in ``Model.kind`` and ``Model.inter_kind``.  A module of
its own, at the bottom of the kit's core, so that the model and the stability analysis both read
them without importing each other."""

# body kinds
STRIKER, INCIDENT, TRANSMITTED, GRAIN = 0, 1, 2, 3
KIND_NAMES = ("striker", "incident", "transmitted", "grain")
# interaction kinds
LINK, STRIKER_CONTACT, BAR_CONTACT, BOND_AB, BOND_BD, FACE_CONTACT = range(6)
INTERACTION_NAMES = ("bar_link", "striker_contact", "bar_bar_contact", "bond_ab", "bond_bd", "face_contact")
