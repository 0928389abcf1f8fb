"""Source text of a user's estimator module, written by tests into a temporary folder OUTSIDE the package
(so the plug-in path imports it as a stranger's code would be imported). It uses only torch and the
documented contract: no BatchNorm, no dropout (so DDP and one process can agree exactly)."""

SOURCE = '''
import torch
import torch.nn as nn

BODY = {"smpl": 69, "smplx": 63}
VERTS = {"smpl": 6890, "smplx": 10475}


class TinyEstimator(nn.Module):
    def __init__(self, task, body_model, width=8, dtype="float32"):
        super().__init__()
        self.task, self.body_model = task, body_model
        self.conv = nn.Conv2d(3, width, 5, stride=4)
        out = 3 + BODY[body_model] + 10 if task == "mesh" else VERTS[body_model]
        self.head = nn.Linear(width, out)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)
        self.to(getattr(torch, dtype))

    def forward(self, batch):
        x = batch["image"].to(self.conv.weight.dtype) / 255.0
        f = torch.relu(self.conv(x)).mean((2, 3))
        y = self.head(f)
        if self.task == "contact":
            return {"contact_logits": y - 2.0, "contact": torch.sigmoid(y - 2.0)}
        n = BODY[self.body_model]
        go = y[:, :3] + torch.tensor([3.14159, 0.0, 0.0], dtype=y.dtype, device=y.device)
        return {"body": {"global_orient": go, "body_pose": y[:, 3 : 3 + n], "betas": y[:, 3 + n :]}}


def make(task, body_model, **args):
    return TinyEstimator(task, body_model, **args)


def wrong_width(task, body_model, **args):
    class Wrong(TinyEstimator):
        def forward(self, batch):
            out = super().forward(batch)
            out["body"]["body_pose"] = out["body"]["body_pose"][:, :10]
            return out
    return Wrong(task, body_model, **args)


def not_a_module(task, body_model, **args):
    return "a string"
'''


def write_user_module(folder, name: str = "my_estimators") -> str:
    """Write the module as ``folder/<name>.py``; returns its path."""
    import os

    path = os.path.join(str(folder), f"{name}.py")
    with open(path, "w", encoding="utf-8") as f:
        f.write(SOURCE)
    return path
