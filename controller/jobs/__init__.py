"""The jobs behind the verbs, each a function of a resolved config."""
