"""Helpers shared by the PJM data tests: write a small CSV file in the PJM layout."""


def write_csv(path, lines, header="Datetime,AEP_MW"):
    path.write_text("\n".join([header, *lines]) + "\n")
    return path
