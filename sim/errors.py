"""Errors a user can fix by editing a model file or a parameter."""


class ModelError(ValueError):
    """A model that cannot be built or run as given.

    The message is one line meant for the person who wrote the model: it names the file,
    the table and key, what is wrong and, where possible, what to do instead.
    """
