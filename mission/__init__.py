"""The ground floor of Concord: the consensus maths and the vocabulary every floor shares.

``maths/`` is the consensus maths, ``protocols/`` the protocols as plug-ins, ``files/`` the
files a person writes (missions, sweeps), ``wire/`` and ``dialect/`` what crosses between
processes; ``frames``, ``vocabulary`` and ``command_line`` are shared by all of them.
Pure apart from reading files and opening sockets where a module says so.
"""
